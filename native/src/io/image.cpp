// SPDX-License-Identifier: GPL-3.0-or-later
#include "facesketch/io/image.h"

#include <algorithm>

namespace facesketch {

Image::Image(int w, int h, int c, float fill)
    : width(w),
      height(h),
      channels(c),
      pixels(static_cast<size_t>(std::max(0, w)) * std::max(0, h) * std::max(0, c), fill) {}

}  // namespace facesketch

// SPDX-License-Identifier: GPL-3.0-or-later
#include <OpenImageIO/imageio.h>

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <stdexcept>

#include "facesketch/error.h"
#include "facesketch/io/image.h"
#include "facesketch/io/read_image.h"
#include "facesketch/io/write_image.h"

namespace facesketch {

namespace {

// OpenImageIO's own limits, set once: no header may make it allocate more than this, nor
// declare more channels (a small crafted file could otherwise ask for gigabytes).
void set_limits() {
  static const bool done = [] {
    OIIO::attribute("limits:imagesize_MB", 1024);
    OIIO::attribute("limits:channels", 16);
    return true;
  }();
  (void)done;
}

// Open a real file with one named plugin (never by the file name: "x.null?RES=..." is then just
// a file name), or by the name when `format` is empty.
std::unique_ptr<OIIO::ImageInput> open_input(const std::string& path, const std::string& format) {
  set_limits();
  if (!std::filesystem::is_regular_file(path)) throw Error(path + ": no such image file");
  if (format.empty()) {
    auto in = OIIO::ImageInput::open(path);
    if (!in) throw Error(path + ": not a readable image (" + OIIO::geterror() + ")");
    return in;
  }
  auto in = OIIO::ImageInput::create(format);
  if (!in) throw Error(path + ": no " + format + " reader (" + OIIO::geterror() + ")");
  OIIO::ImageSpec spec;
  if (!in->open(path, spec))
    throw Error(path + ": not a readable " + format + " image (" + in->geterror() + ")");
  return in;
}

}  // namespace

Image read_image(const std::string& path, const std::string& format) {
  auto in = open_input(path, format);
  const OIIO::ImageSpec& spec = in->spec();
  if (spec.width <= 0 || spec.height <= 0 || spec.nchannels <= 0)
    throw Error(path + ": image is empty");
  if (spec.width > kMaxImageSide || spec.height > kMaxImageSide)
    throw Error(path + ": image is " + std::to_string(spec.width) + "x" +
                std::to_string(spec.height) + ", larger than the supported " +
                std::to_string(kMaxImageSide) + " pixels per side");
  Image img(spec.width, spec.height, spec.nchannels);
  if (!in->read_image(0, 0, 0, spec.nchannels, OIIO::TypeDesc::FLOAT, img.pixels.data()))
    throw Error(path + ": cannot decode image (" + in->geterror() + ")");
  in->close();
  return img;
}

ImageSize read_image_size(const std::string& path, const std::string& format) {
  auto in = open_input(path, format);
  const OIIO::ImageSpec& spec = in->spec();
  ImageSize s{spec.width, spec.height, spec.nchannels};
  in->close();
  return s;
}

void write_image(const Image& image, const std::string& path) {
  if (image.empty() || image.channels <= 0 ||
      image.pixels.size() != static_cast<size_t>(image.width) * image.height * image.channels)
    throw std::invalid_argument("write_image: empty or inconsistent image for " + path);
  const std::filesystem::path target(path);
  const std::string tmp = (target.parent_path() / (".tmp-" + target.filename().string())).string();
  auto out = OIIO::ImageOutput::create(path);
  if (!out) throw Error(path + ": no image writer for this extension (" + OIIO::geterror() + ")");
  OIIO::ImageSpec spec(image.width, image.height, image.channels, OIIO::TypeDesc::UINT8);
  std::vector<float> clamped(image.pixels.size());
  std::transform(image.pixels.begin(), image.pixels.end(), clamped.begin(),
                 [](float v) { return std::clamp(v, 0.0f, 1.0f); });
  // Open the temporary under the real extension's writer: pass the format explicitly.
  if (!out->open(tmp, spec)) {
    throw Error(path + ": cannot write image (" + out->geterror() + ")");
  }
  const bool ok = out->write_image(OIIO::TypeDesc::FLOAT, clamped.data());
  out->close();
  if (!ok) {
    std::remove(tmp.c_str());
    throw Error(path + ": image write failed");
  }
  std::error_code ec;
  std::filesystem::rename(tmp, target, ec);
  if (ec) {
    std::remove(tmp.c_str());
    throw Error(path + ": cannot move the written image into place (" + ec.message() + ")");
  }
}

}  // namespace facesketch

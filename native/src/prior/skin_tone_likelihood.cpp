// SPDX-License-Identifier: GPL-3.0-or-later
#include "facesketch/prior/skin_tone_likelihood.h"

namespace facesketch {

MatrixXdR skin_tone_likelihood(const GaussianMixture& mixture,
                               const Eigen::Ref<const MatrixXdR>& tones) {
  return mixture.posterior(tones);
}

}  // namespace facesketch

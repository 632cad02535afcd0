// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <Eigen/Core>

namespace facesketch {

/// How the sketch was drawn (paper section 5 and Fig. 2).
enum class Projection {
  Perspective,  ///< pinhole: u = cx + f·(X − Cx)/(Cz − Z), v = cy − f·(Y − Cy)/(Cz − Z)
  Parallel,     ///< orthographic: u = cx + s·(X − Cx), v = cy − s·(Y − Cy)
};

/// The sketch's camera in pixels (image origin top-left, x right, y down). The camera looks along
/// the model's −Z axis (the face looks toward +Z) from its centre C, which the estimator finds.
struct Camera {
  Projection projection = Projection::Perspective;
  double focal_length_px = 0.0;           ///< f (perspective); ignored for parallel
  Eigen::Vector2d principal_point{0, 0};  ///< (cx, cy): the centre of projection in the image
  int width = 0;
  int height = 0;
};

/// The default focal length when a landmark file gives no camera: the paper's d = 22 mm over an
/// 8 mm wide field of view (a 20.6° portrait view), i.e. 2.75 × the larger image side in pixels.
constexpr double kDefaultFocalLengthMm = 22.0;
constexpr double kDefaultFieldMm = 8.0;
inline double default_focal_length_px(int width, int height) {
  return kDefaultFocalLengthMm / kDefaultFieldMm *
         static_cast<double>(width > height ? width : height);
}

}  // namespace facesketch

// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <string>
#include <vector>

#include "facesketch/io/array_archive.h"
#include "facesketch/io/image.h"
#include "facesketch/prior/pca.h"
#include "facesketch/types.h"

namespace facesketch {

/// Training settings of the Active Shape Model.
struct ActiveShapeModelOptions {
  int levels = 3;               ///< resolution levels; level l is 2^-l of level 0
  int profile_half_length = 8;  ///< k: a profile has 2k + 1 gradient samples
  int search_half_length = 3;   ///< n_s: candidates at −n_s..n_s level pixels along the normal
  double canonical_face_size = 256;      ///< level-0 size of the ink box, pixels
  double blur_sigma = 2.0;               ///< Gaussian blur of every level, level pixels (0..100)
  double min_explained_variance = 0.98;  ///< shape PCA
  int max_shape_components = 40;
  double covariance_regularization =
      0.05;  ///< ridge added to the profile covariances, × mean variance
};

/// Active Shape Model for the 83 sketch landmarks (Cootes et al. 1995; the appearance model
/// along the contour normals as in van Ginneken et al. 2002, the paper's reference [21]).
///
/// Shape: a Procrustes-aligned PCA of the training landmark sets, x = x̄ + Φᵀ b, with b limited to
/// ±3√λ. Appearance: for every level and landmark, the mean ḡ and the inverse covariance S⁻¹ of
/// the normalised gradient profile g (2k + 1 samples of the ink gradient along the landmark's
/// contour normal, divided by Σ|g|) — a candidate profile's cost is (g − ḡ)ᵀ S⁻¹ (g − ḡ).
/// Images are searched in a canonical frame in which the ink's box has size canonical_face_size.
struct ActiveShapeModel {
  /// Version of the detector section inside the model file (see StatisticalModel).
  static constexpr std::uint32_t kFormatVersion = 1;

  ActiveShapeModelOptions options;
  Pca shape;             ///< dimension 2·#L (x0 y0 x1 ...), mean = x̄ (centred, unit norm)
  MatrixXiR neighbours;  ///< #L by 2: the landmarks whose difference is the contour tangent
  std::vector<MatrixXdR> profile_mean;     ///< [level]: #L by (2k + 1)
  std::vector<MatrixXdR> profile_inverse;  ///< [level]: (#L·(2k + 1)) by (2k + 1), S⁻¹ blocks
  std::vector<Eigen::VectorXd> profile_cost_p90;  ///< [level]: #L, 90th percentile of the
                                                  ///< training cost at the true points
  /// #L: share of the training sketches with ink within ±ink_reach level-0 pixels of the
  /// landmark along its normal (≥ 0.9: an "inked" landmark, which the confidence checks).
  Eigen::VectorXd ink_hit_rate;
  /// Mean pose of the training shapes in the canonical frame: x_canonical = s·R(θ)·x̄ + t.
  double pose_scale = 1.0;
  double pose_rotation = 0.0;
  Eigen::Vector2d pose_translation{0.0, 0.0};
  /// Mean height / width of the training sketches' ink boxes (the alternative initialisations
  /// of a detection whose ink box has another shape, e.g. a drawn neck, use it).
  double box_aspect = 1.0;
  int num_training_images = 0;

  /// How far along the normal (level-0 pixels) ink counts as at a landmark.
  static constexpr double kInkReach = 4.0;

  int num_landmarks() const { return static_cast<int>(neighbours.rows()); }
  int profile_length() const { return 2 * options.profile_half_length + 1; }
  /// Side of the square level-0 canonical image (see canonical_image_size(options)).
  int canonical_image_size() const;
  bool empty() const { return num_training_images == 0; }
};

/// Side of the square level-0 canonical image for these options: 1.5 × the canonical face size,
/// rounded up to a multiple of 2^(levels − 1) so every level halves exactly.
int canonical_image_size(const ActiveShapeModelOptions& options);

/// Contour neighbours of the 83 landmarks (landmarks83.json order): closed loops for the eyes,
/// brows and both lip contours, open chains for the nose side points and the face outline, the
/// nose tip between the alar wings. #L by 2.
MatrixXiR landmark_contour_neighbours_83();

/// Collects training sketches one at a time (so ~200 megapixel images need not be in memory at
/// once) and builds the ActiveShapeModel. Points are pixels of the landmark-file convention.
class ActiveShapeModelTrainer {
 public:
  /// `neighbours` #L by 2 (see landmark_contour_neighbours_83); throws std::invalid_argument for
  /// indices out of range or bad options.
  ActiveShapeModelTrainer(const MatrixXiR& neighbours, const ActiveShapeModelOptions& options = {});
  /// Add one sketch and its #L by 2 true landmarks. Throws std::invalid_argument for a wrong
  /// point count, non-finite points or an image without ink.
  void add(const Image& sketch, const Eigen::Ref<const MatrixXdR>& points);
  int size() const { return static_cast<int>(shapes_.size()); }
  /// Build the model; throws std::invalid_argument with fewer than 10 examples.
  ActiveShapeModel finish() const;

 private:
  MatrixXiR neighbours_;
  ActiveShapeModelOptions options_;
  std::vector<MatrixXdR> shapes_;                 ///< canonical-frame true shapes, #L by 2
  std::vector<std::vector<MatrixXdR>> profiles_;  ///< [level][example]: #L by (2k + 1)
  std::vector<Eigen::VectorXd> ink_hits_;         ///< [example]: #L, 1 where ink is at the point
  std::vector<double> box_aspects_;               ///< [example]: ink box height / width
};

/// Validates a detector from elsewhere: options in range, >= 10 training images, #L >= 3
/// contour neighbours (#L by 2, indices 0..#L-1), the shape PCA (dimension 2·#L, 1..images-1
/// orthonormal centred components, a centred unit-norm mean, total variance at most
/// 4·images/(images-1), finite), the mean pose (finite, scale within 1/1000 to 1000 canonical image
/// sizes, |translation| within 1000), the box aspect in (0.1, 10), ink hit rates in [0, 1], and per
/// level the profile means (#L by 2k+1), inverse covariances (#L·(2k+1) by 2k+1) and 90th-
/// percentile costs (#L, > 0), all finite. Throws facesketch::Error "section <section>: ...".
void validate_active_shape_model(const ActiveShapeModel& model, const std::string& section);

/// Store the model in an archive under `prefix` (e.g. "asm."), with its own section version.
void put_active_shape_model(ArrayArchive& archive, const std::string& prefix,
                            const ActiveShapeModel& model);
/// Read it back; throws facesketch::Error naming the section (the prefix without its dot) and
/// the entry when missing, malformed, invalid (validate_active_shape_model) or of another
/// section version.
ActiveShapeModel get_active_shape_model(const ArrayArchive& archive, const std::string& prefix);

}  // namespace facesketch

// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <Eigen/Core>
#include <string>

#include "facesketch/io/archive_validation.h"
#include "facesketch/model/statistical_model.h"
#include "facesketch/prior/pca_validation.h"

namespace facesketch {

/// Validation of a model that may come from elsewhere: the checksum of a model file can be
/// recomputed by anyone, so it never stops a crafted file; these checks do. One function per
/// section of the file; each throws facesketch::Error "section <name>: <problem> (expected ...)"
/// (load_statistical_model prefixes the path). They only read, and allocate nothing of the
/// checked data's size.

// ---- the model: after reading, and before saving. Each section's function assumes the
// sections listed before it are valid (validate_statistical_model checks them in this order).

/// Section template: mean_vertices #V by 3 (#V >= 3) finite, triangles #F by 3 (#F >= 1) with
/// indices in 0..#V-1, uv #V by 2 in -1..2 (texture coordinates; the rasterizer converts them
/// to texel indices).
void validate_template(const StatisticalModel& model);
/// Section landmarks: #L >= 1 vertices in 0..#V-1 and one name per landmark.
void validate_landmarks(const StatisticalModel& model);
/// Section subjects: #N >= 2; landmarks #N by 3·#L, age #N and tones #N by 3 finite; gender #N
/// in {0, 1}; ethnicity #N in {0, 1, 2}.
void validate_subjects(const StatisticalModel& model);
/// Sections regions and region.<r>: distinct non-empty names; each region's landmarks non-empty
/// in 0..#L-1; its PCA of dimension 3·(its landmark count) and at most #N-1 components.
void validate_regions(const StatisticalModel& model);
/// Sections deformation and deformation.<g>: group 0 is "all", names distinct and known
/// ("all" or <gender>_<ethnicity>); each group's subjects >= 2, distinct, in 0..#N-1 and of the
/// group's labels; PCAs of dimension 3·#F (log R) and 6·#F (S), at most (group size - 1)
/// components; without `partial`, every group's components loaded.
void validate_deformation(const StatisticalModel& model, bool partial = false);
/// Section skin_tones: #K >= 1 weights finite, >= 0, summing to 1; means #K by D and
/// covariances #K by D·D (D = the subjects' tone dimension) finite, each covariance symmetric
/// positive definite; likelihood #N by #K in [0, 1], finite, rows summing to 1.
void validate_skin_tones(const StatisticalModel& model);
/// Every section above, landmark_pca (3·#L, at most #N-1 components), vertex_pca (3·#V, at
/// most #N-1; with `partial` its components may be left out) and the detector, when there is
/// one (validate_active_shape_model, with #L landmarks). `partial`: a load that skipped parts.
void validate_statistical_model(const StatisticalModel& model, bool partial = false);

}  // namespace facesketch

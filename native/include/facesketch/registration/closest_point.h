// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <Eigen/Core>
#include <vector>

#include "facesketch/types.h"

namespace facesketch {

/// Closest point of `p` on the triangle (a, b, c) (Ericson, Real-Time Collision Detection,
/// 5.1.5: Voronoi regions of the vertices, edges and face). Returns the barycentric weights
/// (w_a, w_b, w_c), each in [0, 1], summing to 1; a degenerate triangle gives its closest
/// vertex or edge point.
Eigen::Vector3d closest_point_barycentric(const Eigen::Vector3d& p, const Eigen::Vector3d& a,
                                          const Eigen::Vector3d& b, const Eigen::Vector3d& c);

/// Closest points of many query points: #N rows each.
struct ClosestPoints {
  MatrixX3d points;           ///< #N by 3: the closest point on the surface
  Eigen::VectorXi triangles;  ///< #N: its triangle (row of the mesh's triangles)
  MatrixX3d barycentric;      ///< #N by 3: its weights on that triangle's corners
  Eigen::VectorXd distances;  ///< #N: Euclidean distance to the query point
};

/// Exact closest-point queries on a triangle mesh: a bounding-volume hierarchy (axis-aligned
/// boxes, median split on the longest axis) over the triangles, searched nearest box first
/// with the exact point–triangle distance. Used by the non-rigid ICP of the wrap
/// (facesketch.core.nonrigid.Surface) in place of scipy's k-d tree.
class TriangleMeshClosestPoint {
 public:
  /// `vertices` #V by 3, `triangles` #F by 3 (F ≥ 1) indices into them. Throws
  /// std::invalid_argument on an out-of-range index, non-finite vertices or no triangles.
  TriangleMeshClosestPoint(const Eigen::Ref<const MatrixX3d>& vertices,
                           const Eigen::Ref<const MatrixX3i>& triangles);

  /// The closest surface point of each row of `queries` (#N by 3). Ties go to the lowest
  /// triangle index among those found first. Throws std::invalid_argument on non-finite
  /// queries.
  ClosestPoints query(const Eigen::Ref<const MatrixX3d>& queries) const;

  int triangle_count() const { return static_cast<int>(tris_.rows()); }

 private:
  struct Node {
    Eigen::Vector3d lo, hi;     // bounding box
    int first = 0, count = 0;   // leaf: order_[first, first + count)
    int left = -1, right = -1;  // inner node: children
  };
  int build(int first, int count);
  void nearest(const Eigen::Vector3d& p, int& best_tri, double& best_d2,
               Eigen::Vector3d& best_bary) const;

  MatrixX3d verts_;
  MatrixX3i tris_;
  std::vector<int> order_;
  std::vector<Eigen::Vector3d> centroid_;
  std::vector<Node> nodes_;
};

}  // namespace facesketch

// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <mutex>

namespace facesketch {

/// The scratch memory that a solver's const convenience calls share, in the libigl/eos style
/// "prefactor once, re-solve without allocating". A call that finds it free uses it (its buffers
/// keep their size for the next call). A call made while another thread holds it gets a private
/// Workspace instead: concurrent calls never block, never share buffers and stay correct; they
/// only allocate. A copy of the owner gets its own, empty workspace.
template <class Workspace>
class SharedWorkspace {
 public:
  SharedWorkspace() = default;
  SharedWorkspace(const SharedWorkspace&) {}
  SharedWorkspace& operator=(const SharedWorkspace&) { return *this; }

  /// f(Workspace&) with the shared workspace when it is free, else with a fresh one.
  template <class F>
  decltype(auto) use(F&& f) const {
    std::unique_lock<std::mutex> lock(mutex_, std::try_to_lock);
    if (lock.owns_lock()) return f(workspace_);
    Workspace local;
    return f(local);
  }

 private:
  mutable std::mutex mutex_;
  mutable Workspace workspace_;
};

}  // namespace facesketch

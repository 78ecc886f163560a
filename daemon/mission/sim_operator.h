#pragma once
// The simulated operator at the flight computer (touchdownd sim mode,
// sim.auto_approve_s / sim.auto_reject_s): approves each held site
// `approve_after_s` into its hold, once per hold (a site the planner gives
// up after the approval, unresolved at the hover, is followed by the next
// one's hold, and that one is approved too), or rejects each held site
// `reject_after_s` into its hold so the search goes on (the soak, the fault
// campaign's first run). A negative time is off.

#include <functional>

#include "modules/link/protocol.h"

namespace touchdown {

class SimOperator {
 public:
  // `relay` is how the operator's command reaches the planner: over the seed
  // link (the flight computer relays the ground station's OPERATOR), or the
  // monitor's action when the link is MAVLink, which has no OPERATOR.
  SimOperator(double approve_after_s, double reject_after_s, std::function<void(link::OperatorCommand)> relay)
      : approve_after_s_(approve_after_s), reject_after_s_(reject_after_s), relay_(std::move(relay)) {}
  // Called on the mission clock with whether the planner holds for approval.
  void Watch(double now, bool holding);
  int approvals() const { return approvals_; }
  int rejections() const { return rejections_; }

 private:
  double approve_after_s_, reject_after_s_;
  std::function<void(link::OperatorCommand)> relay_;
  double hold_since_ = -1;
  bool answered_this_hold_ = false;
  int approvals_ = 0, rejections_ = 0;
};

}  // namespace touchdown

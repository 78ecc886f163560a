#include "daemon/mission/sim_operator.h"

#include <glog/logging.h>

namespace touchdown {

void SimOperator::Watch(double now, bool holding) {
  if (!holding) {
    hold_since_ = -1;
    answered_this_hold_ = false;
    return;
  }
  if (answered_this_hold_) return;
  if (hold_since_ < 0) hold_since_ = now;
  if (reject_after_s_ >= 0 && now - hold_since_ >= reject_after_s_) {
    relay_(link::OperatorCommand::kRejectSite);
    ++rejections_;
    answered_this_hold_ = true;
  } else if (approve_after_s_ >= 0 && now - hold_since_ >= approve_after_s_) {
    relay_(link::OperatorCommand::kApproveLanding);
    LOG(INFO) << "sim: operator approval relayed (sim.auto_approve_s)";
    ++approvals_;
    answered_this_hold_ = true;
  }
}

}  // namespace touchdown

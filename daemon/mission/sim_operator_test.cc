#include "daemon/mission/sim_operator.h"

#include <vector>

#include <gtest/gtest.h>

namespace touchdown {
namespace {

using link::OperatorCommand;

TEST(SimOperator, ApprovesEachHoldOnceItsTimeIntoIt) {
  std::vector<std::pair<double, OperatorCommand>> sent;
  double now = 0;
  SimOperator op(5, -1, [&](OperatorCommand c) { sent.emplace_back(now, c); });
  // Two holds: the first approved 5 s in; the planner then gives that site
  // up (unresolved at the hover) and holds at the next, approved 5 s into
  // that hold, not at once (a first version approved only the first hold,
  // and the fault campaign's landing run timed out at the second).
  auto holding = [](double t) { return (t >= 10 && t < 20) || (t >= 30 && t < 45); };
  for (now = 0; now < 60; now += 0.5) op.Watch(now, holding(now));
  ASSERT_EQ(sent.size(), 2u);
  EXPECT_DOUBLE_EQ(sent[0].first, 15);
  EXPECT_DOUBLE_EQ(sent[1].first, 35);
  for (const auto& [t, c] : sent) EXPECT_EQ(c, OperatorCommand::kApproveLanding) << t;
  EXPECT_EQ(op.approvals(), 2);
  EXPECT_EQ(op.rejections(), 0);
}

TEST(SimOperator, RejectsEachHoldOnceAndOffAnswersNothing) {
  std::vector<std::pair<double, OperatorCommand>> sent;
  double now = 0;
  SimOperator op(-1, 8, [&](OperatorCommand c) { sent.emplace_back(now, c); });
  auto holding = [](double t) { return (t >= 10 && t < 30) || (t >= 40 && t < 44); };
  for (now = 0; now < 60; now += 0.5) op.Watch(now, holding(now));
  ASSERT_EQ(sent.size(), 1u);  // the second hold ended before its 8 s
  EXPECT_DOUBLE_EQ(sent[0].first, 18);
  EXPECT_EQ(sent[0].second, OperatorCommand::kRejectSite);
  EXPECT_EQ(op.rejections(), 1);
  SimOperator off(-1, -1, [&](OperatorCommand c) { sent.emplace_back(now, c); });
  for (now = 0; now < 60; now += 0.5) off.Watch(now, true);
  EXPECT_EQ(sent.size(), 1u);
}

}  // namespace
}  // namespace touchdown

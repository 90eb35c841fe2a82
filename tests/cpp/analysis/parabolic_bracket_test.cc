// The parabolic-bracket refinement shared by the batch passivity supremum and the
// certified search's passive-K minimum (cpp/src/analysis/parabolic_bracket.h).
#include "../../../cpp/src/analysis/parabolic_bracket.h"

#include <gtest/gtest.h>

#include <cmath>

namespace hapticrig::analysis::detail {
namespace {

// A parabola's vertex is found in one step, exactly up to rounding.
TEST(ParabolicBracket, AParabolaIsSolvedInOneStep) {
  auto f = [](double x) { return 3.0 - 2.0 * (x - 0.4) * (x - 0.4); };
  ParabolicBracket br{0.1, 0.3, 0.9, f(0.1), f(0.3), f(0.9)};
  RefineParabolicMaximum(br, f, 1, false);
  EXPECT_NEAR(br.x1, 0.4, 1e-14);
  EXPECT_NEAR(br.f1, 3.0, 1e-14);
  EXPECT_LT(br.x0, br.x1);
  EXPECT_LT(br.x1, br.x2);
}

// On a smooth non-quadratic peak (cos near 0) the steps converge to the maximum to
// rounding, the bracket keeps the best point inside, and the minimum of g is the
// maximum of -g step for step (how the certified search's minimum calls it).
TEST(ParabolicBracket, ConvergesToASmoothPeakAndMinimaAreMaximaOfTheNegation) {
  auto f = [](double x) { return std::cos(x - 0.25); };
  ParabolicBracket br{-0.2, 0.1, 0.6, f(-0.2), f(0.1), f(0.6)};
  RefineParabolicMaximum(br, f, 12, true);
  EXPECT_NEAR(br.x1, 0.25, 1e-7);
  EXPECT_NEAR(br.f1, 1.0, 1e-14);
  EXPECT_LE(br.x0, br.x1);
  EXPECT_LE(br.x1, br.x2);
  auto g = [](double x) { return -std::cos(x - 0.25); };
  ParabolicBracket mn{-0.2, 0.1, 0.6, -g(-0.2), -g(0.1), -g(0.6)};
  RefineParabolicMaximum(mn, [&](double x) { return -g(x); }, 12, true);
  EXPECT_EQ(mn.x1, br.x1);
  EXPECT_EQ(mn.f1, br.f1);
}

// A non-finite vertex (three equal values) bisects the larger half instead.
TEST(ParabolicBracket, AFlatBracketBisectsTheLargerHalf) {
  auto f = [](double) { return 1.0; };
  ParabolicBracket br{0.0, 0.25, 1.0, 1.0, 1.0, 1.0};
  RefineParabolicMaximum(br, f, 1, false);
  EXPECT_EQ(br.x1, 0.625);  // (0.25 + 1)/2, f(u) >= f1 moves the best point there
  EXPECT_EQ(br.x0, 0.25);
  EXPECT_EQ(br.x2, 1.0);
}

}  // namespace
}  // namespace hapticrig::analysis::detail

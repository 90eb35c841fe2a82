#pragma once
// Internal to cpp/src/analysis: refinement of a grid maximum by safeguarded
// successive parabolic interpolation (the passivity supremum of the batch
// classifier and, on -f, the passive-K minimum of the certified search's box
// centres).

#include <cmath>

namespace hapticrig::analysis::detail {

// Three abscissae x0 < x1 < x2 [rad] with their values; x1 is the best of the three.
struct ParabolicBracket {
  double x0, x1, x2;
  double f0, f1, f2;
};

// Moves the bracket towards a local maximum of f by `steps` parabolic steps.
// Each step takes the vertex of the parabola through the three points; where the
// vertex is not finite, not strictly inside (x0, x2) or equal to x1, it bisects the
// larger half instead. The new point replaces an end so that x1 stays the best
// value seen (f(u) >= f1 moves x1 to u). With stop_at_rounding the steps stop once
// the bracket is narrower than 1e-15 x1 (nothing can change any more).
// Deterministic: the same inputs give bit-identical brackets.
template <class Fn>
void RefineParabolicMaximum(ParabolicBracket& br, Fn f, int steps, bool stop_at_rounding) {
  double x0 = br.x0, x1 = br.x1, x2 = br.x2, f0 = br.f0, f1 = br.f1, f2 = br.f2;
  for (int it = 0; it < steps; ++it) {
    if (stop_at_rounding && !(x2 - x0 > 1e-15 * x1)) break;
    const double d0 = x1 - x0, d2 = x1 - x2;
    const double num = d0 * d0 * (f1 - f2) - d2 * d2 * (f1 - f0);
    const double den = d0 * (f1 - f2) - d2 * (f1 - f0);
    double u = x1 - 0.5 * num / den;
    if (!std::isfinite(u) || u <= x0 || u >= x2 || u == x1)
      u = (x2 - x1 > x1 - x0) ? 0.5 * (x1 + x2) : 0.5 * (x0 + x1);
    const double fu = f(u);
    const bool is_left = u < x1, up = fu >= f1;
    const double nx0 = is_left ? (up ? x0 : u) : (up ? x1 : x0);
    const double nx2 = is_left ? (up ? x1 : x2) : (up ? x2 : u);
    const double nf0 = is_left ? (up ? f0 : fu) : (up ? f1 : f0);
    const double nf2 = is_left ? (up ? f1 : f2) : (up ? f2 : fu);
    if (up) {
      x1 = u;
      f1 = fu;
    }
    x0 = nx0;
    x2 = nx2;
    f0 = nf0;
    f2 = nf2;
  }
  br = {x0, x1, x2, f0, f1, f2};
}

}  // namespace hapticrig::analysis::detail

"""Newton iterations and wall time of pendulum-flexible and slider-crank-flexible (no frame reuse: stale matrices) against
their Exudyn FFRF twins in the same run, for kernels.STALE_REMAINING (a compile-time constant: edit it, rerun, compare).

    python tools/bench_newton_iterations.py
"""
import statistics
from fncf_exu.bridges import exudyn_multibody as em
from fncf_exu.multibody_scenarios import (PendulumFlexible, SliderCrankFlexible, pendulum_flexible_system,
                                          slider_crank_flexible_system)
from fncf_exu.system import SolveDynamic, time_step_settings
cases = {"pendulum-flexible": (PendulumFlexible(), pendulum_flexible_system, em.run_pendulum_flexible_ffrf, 1.0),
         "slider-crank-flexible": (SliderCrankFlexible(), slider_crank_flexible_system, em.run_slider_crank_flexible_ffrf, 0.9)}
def main():
  for name, (sc, make, ffrf, rho) in cases.items():
      model = (sc.beam if hasattr(sc, "beam") else sc.rod).model()
      def fncf():
          s = time_step_settings(1e-4, sc.t_end); s.timeIntegration.generalizedAlpha.spectralRadius = rho
          r = SolveDynamic(make(model, sc), s); return r.info["wall_time_s"], r.info["newton_iterations"]
      fncf()
      t, e = [], []
      for _ in range(3):
          w, it = fncf(); t.append(w); e.append(ffrf(model, sc, 1e-4, sc.t_end, spectral_radius=rho)["wall_time_s"])
      print(f"{name}: fncf {statistics.median(t):.3f} s, newton iterations {it}, exudyn {statistics.median(e):.3f} s, fncf/exudyn {statistics.median(t)/statistics.median(e):.3f}", flush=True)


if __name__ == "__main__":
    main()

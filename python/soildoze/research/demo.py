"""A short demonstration of the soil model: ``python -m soildoze.research.demo``.

Prints, for each soil preset at its default relative density, the derived soil properties
and the FEE cutting force of a 2 m blade at three depths, beside the Rankine passive
thrust of a smooth vertical wall that the FEE reduces to.
"""

from __future__ import annotations

import math

import numpy as np

import soildoze


def main() -> None:
    """Prints the demo tables."""
    depths = np.array([0.05, 0.1, 0.2])
    width = 2.0
    rho = math.radians(80.0)
    print(f"soildoze {soildoze.__version__}: FEE cutting force of a {width:.0f} m blade, "
          "10 deg from vertical, flat ground, no surcharge\n")
    header = (f"{'soil':<8}{'I_d':>5}{'e':>7}{'phi deg':>9}{'c kPa':>8}{'gamma kN/m3':>13}"
              + "".join(f"{f'Fx@{d:.2f}m kN':>14}" for d in depths) + f"{'beta deg':>10}")
    print(header)
    print("-" * len(header))
    for name in soildoze.SoilMaterial.presets():
        soil = soildoze.SoilMaterial.preset(name)
        p = soil.properties()
        out = soildoze.fee(depth=depths, blade_angle=rho, surface_angle=0.0,
                           friction_angle=p["friction_angle"], cohesion=p["cohesion"],
                           unit_weight=p["unit_weight"],
                           tool_friction_angle=p["tool_friction_angle"],
                           adhesion=p["adhesion"], surcharge=0.0)
        fx = out["fx"] * width / 1e3
        print(f"{soil.name:<8}{p['relative_density']:>5.2f}{p['void_ratio']:>7.3f}"
              f"{math.degrees(p['friction_angle']):>9.1f}{p['cohesion'] / 1e3:>8.1f}"
              f"{p['unit_weight'] / 1e3:>13.2f}" + "".join(f"{v:>14.2f}" for v in fx)
              + f"{math.degrees(float(out['beta'][0])):>10.2f}")
    print("\nCheck against Rankine (smooth vertical wall, dry sand, phi = 35 deg, d = 0.2 m):")
    phi, gamma, d = math.radians(35.0), 16_000.0, 0.2
    out = soildoze.fee(depth=d, blade_angle=math.pi / 2, surface_angle=0.0, friction_angle=phi,
                       cohesion=0.0, unit_weight=gamma, tool_friction_angle=0.0, adhesion=0.0,
                       surcharge=0.0)
    kp = math.tan(math.pi / 4 + phi / 2) ** 2
    print(f"  FEE {float(out['force']):.3f} N/m, Rankine 0.5 gamma d^2 Kp = "
          f"{0.5 * gamma * d * d * kp:.3f} N/m, beta* = {math.degrees(float(out['beta'])):.4f} "
          f"deg (pi/4 - phi/2 = {45 - 35 / 2:.4f} deg)")


if __name__ == "__main__":
    main()

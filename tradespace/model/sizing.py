"""A first-order mass model of the morphing aeroshell (docs/model.md §9).

With ``mass_model = "sized"`` the entry mass is not a free input but follows from the
design: the payload plus four components, each a plain function of floats,

    m_entry = m_payload + m_arms + m_fabric + m_nose_tps + m_actuators

- arms: N arms of length L with a linear density λ_arm (composite struts with their
  end fittings), m_arms = N λ_arm L;
- fabric: flexible heat-shield fabric over the panels at their largest extent (every
  arm at its upper deflection bound, where each triangle (0, p_j, p_{j+1}) is widest),
  m_fabric = σ_fabric A_fabric;
- nose TPS: a rigid ablator over the hemispherical nose cap 2π r_n², areal density
  σ_nose = σ_backing + f_margin Q / H_eff from the stagnation heat load Q of the run
  (the ablator that recedes at an effective heat of ablation H_eff, with a margin, on
  an insulating backing);
- actuators: one per arm, m_act each.

Every coefficient is a field of :class:`SizingCoefficients` with its assumption stated
there and in docs/model.md §9. The nose mass depends on the heat load, which depends on
the trajectory flown with that mass: :func:`size_vehicle` takes the heat load, and
:func:`tradespace.ocp.solve.solve_sized` iterates solve → heat load → mass to a fixed
point (relative change ≤ :data:`MASS_TOL`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .backend import exp

#: relative change of the entry mass at which the sizing fixed point is converged
MASS_TOL = 1e-3
#: J/m² in one kJ/cm²
J_M2_PER_KJ_CM2 = 1e7

#: component names, in the order of the stored columns ``mass_<name>_kg``
COMPONENTS = ("arms", "fabric", "nose_tps", "actuators")


@dataclass(frozen=True)
class SizingCoefficients:
    """Coefficients of the mass model (stated assumptions, docs/model.md §9).

    arm_linear_density_kg_m : λ_arm [kg/m], a carbon-composite strut with its hinge
        and tip fittings. Assumed 2.0 kg/m: a 60 mm × 2 mm CFRP tube is 0.6 kg/m
        (1600 kg/m³), times about 3 for fittings, joints and the panel attachment.
    fabric_areal_density_kg_m2 : σ_fabric [kg/m²] of the flexible TPS layup (outer
        carbon cloth plus insulator layers). Assumed 1.0 kg/m², the order of the
        flexible layups of deployable decelerators (NASA ADEPT's carbon-fabric skin,
        HIAD's flexible TPS); not a cited value for a specific layup.
    nose_backing_kg_m2 : σ_backing [kg/m²], insulator and carrier structure under the
        nose ablator, whatever the heat load. Assumed 5.0 kg/m².
    ablator_heat_of_ablation_mj_kg : H_eff [MJ/kg], effective heat of ablation of a
        low-density carbon-phenolic (PICA-class) ablator. Assumed 50 MJ/kg.
    ablator_margin : f_margin [-], thickness margin on the receded mass (recession,
        conduction into the backing, uncertainty). Assumed 2.
    actuator_mass_kg : m_act [kg] per arm, an electromechanical rotary actuator with
        its gearbox. Assumed 3.0 kg.
    arm_max_deflection_deg : deflection at which the fabric is widest (Table 2's upper
        arm bound, 70°).
    """

    arm_linear_density_kg_m: float = 2.0
    fabric_areal_density_kg_m2: float = 1.0
    nose_backing_kg_m2: float = 5.0
    ablator_heat_of_ablation_mj_kg: float = 50.0
    ablator_margin: float = 2.0
    actuator_mass_kg: float = 3.0
    arm_max_deflection_deg: float = 70.0


DEFAULT_COEFFICIENTS = SizingCoefficients()


def panel_area_m2(arm_length_m: float, n_arms: int, deflection_deg: float) -> float:
    """Area of one triangle (0, p_j, p_{j+1}) with both arms at ``deflection_deg``:
    ½ L² sin θ, with cos θ = cos² u + sin² u cos(2π/N) the angle between the arms."""
    u = math.radians(deflection_deg)
    cos_t = math.cos(u) ** 2 + math.sin(u) ** 2 * math.cos(2.0 * math.pi / n_arms)
    return 0.5 * arm_length_m**2 * math.sqrt(max(0.0, 1.0 - cos_t * cos_t))


def fabric_area_m2(arm_length_m: float, n_arms: int,
                   c: SizingCoefficients = DEFAULT_COEFFICIENTS) -> float:
    """Fabric area: the N panels at their largest extent [m²]."""
    return n_arms * panel_area_m2(arm_length_m, n_arms, c.arm_max_deflection_deg)


def arms_mass_kg(arm_length_m: float, n_arms: int,
                 c: SizingCoefficients = DEFAULT_COEFFICIENTS) -> float:
    """m_arms = N λ_arm L [kg]."""
    return n_arms * c.arm_linear_density_kg_m * arm_length_m


def fabric_mass_kg(arm_length_m: float, n_arms: int,
                   c: SizingCoefficients = DEFAULT_COEFFICIENTS) -> float:
    """m_fabric = σ_fabric A_fabric [kg]."""
    return c.fabric_areal_density_kg_m2 * fabric_area_m2(arm_length_m, n_arms, c)


def nose_areal_density_kg_m2(heat_load_kj_cm2: float,
                             c: SizingCoefficients = DEFAULT_COEFFICIENTS) -> float:
    """σ_nose = σ_backing + f_margin Q / H_eff [kg/m²] (Q the stagnation heat load)."""
    q_j_m2 = max(0.0, heat_load_kj_cm2) * J_M2_PER_KJ_CM2
    return c.nose_backing_kg_m2 + c.ablator_margin * q_j_m2 / (c.ablator_heat_of_ablation_mj_kg
                                                               * 1e6)


def nose_tps_mass_kg(nose_radius_m: float, heat_load_kj_cm2: float,
                     c: SizingCoefficients = DEFAULT_COEFFICIENTS) -> float:
    """m_nose = σ_nose · 2π r_n² (the hemispherical cap) [kg]."""
    return nose_areal_density_kg_m2(heat_load_kj_cm2, c) * 2.0 * math.pi * nose_radius_m**2


def actuators_mass_kg(n_arms: int, c: SizingCoefficients = DEFAULT_COEFFICIENTS) -> float:
    """m_actuators = N m_act [kg]."""
    return n_arms * c.actuator_mass_kg


@dataclass(frozen=True)
class MassBreakdown:
    """The sized masses of one design [kg]; ``entry_mass_kg`` is their exact sum."""

    payload_mass_kg: float
    arms: float
    fabric: float
    nose_tps: float
    actuators: float
    heat_load_kj_cm2: float  # the heat load the nose was sized for
    iterations: int = 0  # fixed-point solves it took (0: not iterated)

    @property
    def entry_mass_kg(self) -> float:
        total = self.payload_mass_kg  # summed left to right in COMPONENTS order
        for k in COMPONENTS:
            total += getattr(self, k)
        return total

    @property
    def payload_fraction(self) -> float:
        return self.payload_mass_kg / self.entry_mass_kg

    def columns(self) -> dict[str, float]:
        """The runs-table columns of this breakdown."""
        out = {"entry_mass_kg": self.entry_mass_kg, "payload_fraction": self.payload_fraction}
        out.update({f"mass_{k}_kg": getattr(self, k) for k in COMPONENTS})
        out["sizing_iterations"] = float(self.iterations)
        return out


def size_vehicle(payload_mass_kg: float, n_arms: int, arm_length_m: float,
                 nose_radius_m: float, heat_load_kj_cm2: float,
                 c: SizingCoefficients = DEFAULT_COEFFICIENTS, iterations: int = 0,
                 ) -> MassBreakdown:
    """The mass breakdown of a design for a given stagnation heat load."""
    return MassBreakdown(
        payload_mass_kg=float(payload_mass_kg),
        arms=arms_mass_kg(arm_length_m, n_arms, c),
        fabric=fabric_mass_kg(arm_length_m, n_arms, c),
        nose_tps=nose_tps_mass_kg(nose_radius_m, heat_load_kj_cm2, c),
        actuators=actuators_mass_kg(n_arms, c),
        heat_load_kj_cm2=float(heat_load_kj_cm2),
        iterations=iterations,
    )


__all__ = [
    "COMPONENTS", "DEFAULT_COEFFICIENTS", "MASS_TOL", "MassBreakdown", "SizingCoefficients",
    "actuators_mass_kg", "arms_mass_kg", "fabric_area_m2", "fabric_mass_kg",
    "nose_areal_density_kg_m2", "nose_tps_mass_kg", "panel_area_m2", "size_vehicle",
]


# ------------------------------------------------------------------------------------
# the sizing closure inside the NLP, and the rocket equation of the gross mass

#: standard gravity g₀ of the rocket equation [m/s²] (the definition of I_sp in seconds)
STANDARD_GRAVITY = 9.80665


def entry_mass_expr(payload_mass_kg, n_arms: int, arm_length_m, nose_radius_m,
                    heat_load_kj_cm2, c: SizingCoefficients = DEFAULT_COEFFICIENTS):
    """m_entry = m_payload + m_arms + m_fabric + m_nose + m_act written with arithmetic
    only, so payload, arm length, nose radius and heat load may be CasADi symbols (the
    sizing closure of the gross-mass NLP). The arm count is an integer of the vehicle
    family. Equal to :func:`size_vehicle`'s ``entry_mass_kg`` for a heat load ≥ 0 (the
    stagnation heat load ∫q̇ dt of a trajectory always is; the float model clips a
    negative one to 0)."""
    fabric_per_l2 = c.fabric_areal_density_kg_m2 * fabric_area_m2(1.0, n_arms, c)
    sigma_nose = (c.nose_backing_kg_m2 + c.ablator_margin * heat_load_kj_cm2
                  * J_M2_PER_KJ_CM2 / (c.ablator_heat_of_ablation_mj_kg * 1e6))
    return (payload_mass_kg + n_arms * c.arm_linear_density_kg_m * arm_length_m
            + fabric_per_l2 * arm_length_m**2
            + sigma_nose * 2.0 * math.pi * nose_radius_m**2
            + n_arms * c.actuator_mass_kg)


def gross_mass_kg(entry_mass_kg, dv_mps, isp_s):
    """The rocket equation m_gross = m_entry · exp(ΔV / (g₀ I_sp)) [kg]: the mass in the
    parking orbit before the de-orbit burn, when the propellant of all the mission's
    burns (ΔV in total) is carried from there (floats or CasADi symbols)."""
    return entry_mass_kg * exp(dv_mps / (STANDARD_GRAVITY * isp_s))


def propellant_mass_kg(entry_mass_kg: float, dv_mps: float, isp_s: float) -> float:
    """The propellant of the rocket equation, m_entry · (exp(ΔV / (g₀ I_sp)) − 1) [kg]
    (floats; ``expm1`` keeps it accurate for a small ΔV): the gross mass is
    m_entry + this."""
    return entry_mass_kg * math.expm1(dv_mps / (STANDARD_GRAVITY * isp_s))


__all__ += ["STANDARD_GRAVITY", "entry_mass_expr", "gross_mass_kg", "propellant_mass_kg"]

"""rotorpy's ``quad_params`` for a quadjax vehicle (the mapping of ``docs/model.md``,
"Conformance with rotorpy"): rotor ``i`` at ``l (x̂_i, ŷ_i, 0)``, ``dir_i = −s_i``,
``k_eta = b``, ``k_m = d``; no aerodynamics, no speed limits."""

import numpy as np

from quadjax.core._frames import frame_of


def rotorpy_params(q, **extra) -> dict:
    fr = frame_of(q.frame)
    out = {
        "mass": float(q.mass),
        "Ixx": float(q.ix),
        "Iyy": float(q.iy),
        "Izz": float(q.iz),
        "Ixy": 0.0,
        "Ixz": 0.0,
        "Iyz": 0.0,
        "c_Dx": 0.0,
        "c_Dy": 0.0,
        "c_Dz": 0.0,
        "num_rotors": 4,
        "rotor_pos": {f"r{i + 1}": float(q.arm) * np.array([r[0], r[1], 0.0]) for i, r in enumerate(fr.rotors)},
        "rotor_directions": np.array([-r[2] for r in fr.rotors]),
        "rotor_speed_min": 0.0,
        "rotor_speed_max": 1e9,
        "k_eta": float(q.b),
        "k_m": float(q.d),
        "k_d": 0.0,
        "k_z": 0.0,
        "k_flap": 0.0,
        "tau_m": float(q.tau_m),
    }
    out.update(extra)
    return out

"""The named parameter layout (sma_grip_env.physics.layout; docs/model.md §5.7): every kernel
block is packed, unpacked and indexed from its own field list, with the same names from the
preset to the kernel, and domain randomization is one more column of the per-env matrix."""

from __future__ import annotations

import numpy as np
import pytest

from sma_grip_env.envs import core
from sma_grip_env.envs import kernel as K
from sma_grip_env.envs import task as tk
from sma_grip_env.envs.vector_env import SMAGripVectorEnv
from sma_grip_env.physics import finger as fg
from sma_grip_env.physics import layout as L
from sma_grip_env.physics import tendon as td
from sma_grip_env.physics import thermal


def _numbered(block, start=1.0, tail=5):
    """An instance of a block whose floats are 1, 2, 3, ... in field order (modes: their last
    member; flags True; ints 7) — so every stored float is distinct."""
    kw, v = {}, start
    for f in L.fields_of(block):
        if f.kind == "mode":
            kw[f.name] = list(f.mode)[-1]
        elif f.kind == "bool":
            kw[f.name] = True
        elif f.kind == "int":
            kw[f.name] = 7
        elif f.kind == "tail":
            kw[f.name] = np.arange(tail, dtype=float) + 1000.0
        elif f.kind == "array":
            kw[f.name] = np.arange(v, v + f.size).reshape(f.shape)
            v += f.size
        else:
            kw[f.name] = v
            v += 1
    return block(**kw)


def _same(a, b):
    for name in type(a)._fields:
        x, y = getattr(a, name), getattr(b, name)
        np.testing.assert_array_equal(np.asarray(x, dtype=float), np.asarray(y, dtype=float), err_msg=name)


def test_shared_layout_round_trips_and_indexes_every_field():
    blocks = [_numbered(b, start=100.0 * (j + 1)) for j, b in enumerate(K.SHARED.blocks)]
    P = K.SHARED.pack(*blocks)
    for want, got in zip(blocks, K.SHARED.unpack(P)):
        _same(want, got)
    # the generated offsets point at each field's first float; the table is the tail
    for b, v in zip(K.SHARED.blocks, blocks):
        for f in L.fields_of(b):
            x = np.asarray(getattr(v, f.name), dtype=float).reshape(-1)
            at = K.SHARED.index(b, f.name)
            np.testing.assert_array_equal(P[at:at + x.size], x, err_msg=f"{b.__name__}.{f.name}")
    assert K.SHARED.index(td.ForceK, "table_N") == K.SHARED.size == P.size - 5
    # the compiled unpack gives the same numbers (the tuple form: arrays as tuples)
    for want, got in zip(blocks, K._shared_params(P)):
        _same(want, got)


def test_modes_are_named_at_the_python_level():
    task = tk.compile_task(tk.TaskConfig(preset="default"))
    fm, fo, tkk, stp = K.SHARED.unpack(K.pack_shared(task))
    assert fo.model is td.ForceLaw.two_state and stp.integrator is K.Integrator.ros2
    assert stp.relaxation is True and stp.action_repeat == 1 and isinstance(stp.n_substeps, int)
    th, kin = K.ENV.unpack(K.pack_env(task.model.thermal, task.model.kinetics))
    assert th.convection is thermal.Convection.churchill_chu and th.resistance is thermal.Resistance.phase
    thesis = tk.compile_task(tk.TaskConfig(preset="thesis"))
    th, _ = K.ENV.unpack(K.pack_env(thesis.model.thermal, thesis.model.kinetics))
    assert th.convection is thermal.Convection.constant and th.resistance is thermal.Resistance.constant
    assert K.SHARED.unpack(K.pack_shared(thesis))[1].model is td.ForceLaw.thesis


def test_per_env_layout_is_structure_of_arrays_with_the_block_names():
    """(fields, envs): each field's row is contiguous over the envs (issue 16), and the
    generated readers give each env's set and the whole rows."""
    venv = SMAGripVectorEnv(num_envs=6, randomization=True)
    venv.reset(seed=3)
    Pe = venv._Pe
    assert Pe.shape == (K.N_ENV_PARAMS, 6) and Pe.flags.c_contiguous
    th, kin = K.ENV.unpack(Pe)
    rows_th, rows_kin = K.env_param_rows(Pe)
    for e in range(6):
        set_th, set_kin = K._env_params(Pe, e)
        for name in ("T_amb_K", "heat_capacity_J_K", "h_W_m2K", "convection_scale", "R_ohm", "R_M_ohm"):
            assert getattr(set_th, name)[0] == getattr(th, name)[e] == getattr(rows_th, name)[e] \
                == Pe[K.ENV.row(thermal.ThermalK, name), e]
        for name in kin._fields:
            assert getattr(set_kin, name)[0] == getattr(kin, name)[e] == getattr(rows_kin, name)[e]
        assert set_th.convection == thermal.Convection.churchill_chu
    assert np.shares_memory(th.R_ohm, Pe) and th.R_ohm.flags.c_contiguous
    # every sub-env's column is the packed model of its own (lazily built) preset
    for e, pre in enumerate(venv.presets):
        one = tk.compile_task(venv.config, pre, limits_from=venv.base_task).model
        np.testing.assert_array_equal(Pe[:, e], K.pack_env(one.thermal, one.kinetics)[:, 0])


def test_thermal_fields_carry_the_parameter_names_and_derived_formulas():
    from sma_grip_env.params import load_preset

    p = load_preset("default").params
    th = thermal.thermal_k(p.coil, p.thermal)
    for name in ("T_amb_K", "h_W_m2K", "convection_scale", "emissivity", "R_ohm"):
        assert th[thermal.ThermalK._fields.index(name)][0] == getattr(p.thermal, name)
    c = p.coil
    assert th.heat_capacity_J_K[0] == p.thermal.rho_kg_m3 * c.cross_section_m2 * c.wire_length_m * p.thermal.c_J_kgK
    assert th.surface_area_m2[0] == c.surface_area_m2 and th.d_m[0] == c.d_m
    assert th.R_M_ohm[0] == p.thermal.resistivity_M_ohm_m * (c.wire_length_m / c.cross_section_m2)


def test_finger_and_task_fields_carry_the_parameter_names_and_units():
    """docs/model.md §5.7: a FingerModel field that is a finger.* parameter or a FingerParams
    property has its name and its value; the TaskK reward weights are the reward.* keys,
    reward_<key> with the unit the weight is applied per (task.advance_1)."""
    import re
    import types

    from sma_grip_env.params import load_preset

    fp = load_preset("default").params.finger
    fm = fg.build_finger_model(fp)
    named = [n for n in fg.FingerModel._fields if hasattr(fp, n)]
    assert set(named) == {"l_m", "joint1_x_m", "K_Nm_per_rad", "r_m", "J_com_kgm2", "contact_angle_rad",
                          "relax_time_s", "relax_flow_angle_rad", "contact_stiffness_Nm_per_rad",
                          "contact_smoothing_rad", "beta_rayleigh_s"}
    for n in named:
        np.testing.assert_array_equal(np.asarray(getattr(fm, n), dtype=float),
                                      np.asarray(getattr(fp, n), dtype=float), err_msg=n)
    assert all(re.search(r"_(m|s|rad|Nm|kgm2|Nm_per_rad|Nms_per_rad)$", n) for n in fg.FingerModel._fields)

    weights = tk.RewardWeights(time=1.5, overheat=2.5, not_held=3.5, energy=0.25, shaping=0.5, shaping_thermal=0.75,
                               damage=11.0, shaping_gamma=0.97)
    cfg = tk.TaskConfig(reward=weights)
    nums = {n: 0.0 for n in tk.Task._fields if n not in ("config", "preset", "model")}
    tkk = tk.task_k(types.SimpleNamespace(config=cfg, **nums))
    units = {"time": "_per_s", "overheat": "_per_s_per_10K", "not_held": "_per_s", "energy": "_per_J"}
    for key in tk.RewardWeights.__dataclass_fields__:
        if key == "shaping_thermal_to":  # a mode of the potential, compiled into warm_to_K
            continue
        name = f"reward_{key}{units.get(key, '')}"
        assert getattr(tkk, name) == getattr(weights, key), key
    assert [n for n in tkk._fields if n.startswith("reward_")] == \
        [f"reward_{k}{units.get(k, '')}" for k in tk.RewardWeights.__dataclass_fields__ if k != "shaping_thermal_to"]


@pytest.mark.parametrize("knob, rows", [
    ("convection_scale", {"convection_scale"}),
    ("resistance_scale", {"R_ohm", "R_M_ohm", "R_A_ohm"}),
    ("T_amb_offset_K", {"T_amb_K"}),
    ("transformation_offset_K", {"As_K", "Af_K", "Ms_K", "Mf_K"}),
])
@pytest.mark.parametrize("preset", ["default", "thesis"])
def test_each_randomization_knob_edits_one_meaning(knob, rows, preset):
    """A draw that moves one knob changes exactly that knob's rows of the parameter set
    (convection_scale scales either convection law; h_W_m2K stays the preset's)."""
    p = core.make_params(tk.compile_task(tk.TaskConfig(preset=preset)))
    identity = {"convection_scale": 1.0, "resistance_scale": 1.0, "T_amb_offset_K": 0.0, "transformation_offset_K": 0.0}
    assert np.array_equal(core.parameter_set(p, identity), p.nominal_set)
    moved = core.parameter_set(p, {**identity, knob: 1.1 if knob.endswith("scale") else 2.0})
    names = [f"{b.__name__}.{f}" for b in K.ENV.blocks for f in b._fields]
    changed = {n.split(".")[1] for n, a, b in zip(names, moved[:, 0], p.nominal_set[:, 0]) if a != b}
    assert changed == rows


@pytest.mark.parametrize("preset", ["default", "thesis"])
def test_a_randomized_parameter_set_equals_the_compiled_randomized_task(preset):
    cfg = tk.TaskConfig.from_kwargs(preset=preset, randomization=True)
    p = core.make_params(tk.compile_task(cfg))
    rng = np.random.default_rng(5)
    for _ in range(5):
        s = tk.draw(cfg.randomization, rng)
        m = tk.compile_task(cfg, tk.randomized_preset(p.task.preset, s)).model
        assert np.array_equal(core.parameter_set(p, s), K.pack_env(m.thermal, m.kinetics))
        assert core.randomized_task(p, s).model.params == m.params


def test_layout_rejects_what_it_cannot_store():
    from typing import NamedTuple

    class Bad(NamedTuple):
        name: str

    with pytest.raises(TypeError, match="Bad.name"):
        L.fields_of(Bad)
    with pytest.raises(TypeError, match="per-set"):
        L.Columns(fg.FingerModel)

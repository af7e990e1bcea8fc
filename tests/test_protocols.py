"""The hooks the simulator uses beyond ``Controller``/``Plant`` are declared in Protocols,
and the simulation block reaches the plant through them, never into its internals."""

import ast
from pathlib import Path


from quadmpc.controllers.interface import CompiledController, TakesDisturbances
from quadmpc.controllers.registry import make_controller
from quadmpc.plants import CompiledPlant, PlantSettings, RecordingPlant, make_plant
from quadmpc.scenarios import builtin

SIMULATION = Path(__file__).resolve().parents[1] / "src" / "quadmpc" / "simulation"
PLANT_INTERNALS = {"rotor_mixing", "kernel_motors", "constants", "rotor_limits", "drag",
                   "_mix", "_aero", "_geometry"}


def test_the_built_in_plant_offers_its_compiled_arrays_and_records_only_when_paper():
    params = builtin("hover").params
    paper, extended = (make_plant(PlantSettings(motor_dynamics=m), params, 0.01)
                       for m in (False, True))
    for plant in (paper, extended):
        assert isinstance(plant, CompiledPlant) and isinstance(plant, RecordingPlant)
        mixing, limits, constants, motors, drag = plant.compiled_arrays()
        assert mixing.shape == (4, 4) and limits.tolist() == [params.rotor_min, params.rotor_max]
        assert drag.shape == (3,) and motors[0] == plant.extended
    assert paper.can_record and not extended.can_record


def test_a_plain_plant_is_neither_compiled_nor_recording():
    class Plain:
        name = "plain"

        def reset(self, state, rotor_speeds):
            pass

        def advance(self, commanded_speeds, duration, wind, force_earth, wrench_body):
            pass

    assert not isinstance(Plain(), CompiledPlant) and not isinstance(Plain(), RecordingPlant)


def test_only_the_offset_free_cascade_takes_disturbances_from_an_estimator():
    s = builtin("hover")
    takes = {name: isinstance(make_controller(s.with_(controller=name)), TakesDisturbances)
             for name in ("lpv-mpc", "lpv-mpc-of", "lqr", "se3")}
    assert takes == {"lpv-mpc": False, "lpv-mpc-of": True, "lqr": False, "se3": False}
    assert all(isinstance(make_controller(s.with_(controller=name)), CompiledController)
               for name in takes)


def test_the_simulation_block_reads_no_plant_internals():
    reached = []
    for path in sorted(SIMULATION.glob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if (isinstance(node, ast.Attribute) and node.attr in PLANT_INTERNALS
                    and "plant" in ast.unparse(node.value)):
                reached.append(f"{path.name}:{node.lineno} {ast.unparse(node)}")
    assert reached == []

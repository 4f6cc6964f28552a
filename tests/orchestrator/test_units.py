"""Values with a unit (issue 28, item 1; orchestrator/core/units.py): converted to the unit the
variable declares in its modelDescription.xml, a plain number taken as already in it, and a
unit of another dimension refused naming both. The conversions are worked by hand here."""
import math

import pytest
from fmpy.model_description import BaseUnit, ModelDescription, ScalarVariable, Unit

from orchestrator.core.scenario import ScenarioError, scenario_from_dict
from orchestrator.core.simulation import simulate
from orchestrator.core.units import UnitError, in_declared_unit, parse_unit, split_number_and_unit
from orchestrator.options import parse_sets

# The unit definitions our FMUs declare (slave_support/specs.py, as fmpy reads them).
DECLARED = {"mA": BaseUnit(A=1, factor=1e-3), "kg": BaseUnit(kg=1), "Pa": BaseUnit(kg=1, m=-1, s=-2),
            "rad": BaseUnit(rad=1), "mA/rad": BaseUnit(A=1, rad=-1, factor=1e-3), "s": BaseUnit(s=1),
            "m3/s": BaseUnit(m=3, s=-1), "1": BaseUnit()}


def _declared(unit: str):
    """(variable, model description) of a Real parameter 'x' declared in `unit`."""
    md = ModelDescription()
    md.unitDefinitions = [Unit(name=name, baseUnit=base) for name, base in DECLARED.items()]
    md.unitDefinitions.append(Unit(name="m2/(s.Pa0.5)"))  # declared by name only, as our kq is
    variable = ScalarVariable(name="x", valueReference=0)
    variable.type, variable.unit = "Real", unit
    return variable, md


@pytest.mark.parametrize("text,unit,expected", [
    ("40mA", "mA", 40.0),
    ("0.04A", "mA", 40.0),  # 0.04 A / (1e-3 A per mA)
    ("0.04 A", "mA", 40.0),
    ("40", "mA", 40.0),  # a plain number is in the declared unit
    ("22kg", "kg", 22.0),
    ("22000g", "kg", 22.0),  # 22000 x 1e-3 kg
    ("315bar", "Pa", 315e5),  # 315 x 1e5 Pa
    ("31.5MPa", "Pa", 31.5e6),
    ("1.5GPa", "Pa", 1.5e9),
    ("20deg", "rad", 20.0 * math.pi / 180.0),  # 0.349066 rad
    ("-7.5 deg", "rad", -7.5 * math.pi / 180.0),
    ("0.18A/rad", "mA/rad", 180.0),  # 0.18 A/rad / 1e-3
    ("5ms", "s", 0.005),
    ("1.2L/min", "m3/s", 1.2e-3 / 60.0),  # 2e-5 m3/s
    ("1e-5 m2/(s.Pa0.5)", "m2/(s.Pa0.5)", 1e-5),  # a unit declared by name only: that very name
])
def test_a_value_with_a_unit_is_converted_to_the_declared_unit(text, unit, expected):
    variable, md = _declared(unit)
    assert in_declared_unit("plant.x", text, variable, md) == pytest.approx(expected, rel=1e-12)


@pytest.mark.parametrize("text,unit,words", [
    ("22mA", "kg", ["plant.x = '22mA'", "mA is a current (A)", "declared in kg, a mass (kg)", "dimensions differ"]),
    ("315bar", "mA", ["bar is a pressure (kg.m-1.s-2)", "declared in mA, a current (A)"]),
    ("20deg", "Pa", ["deg is an angle (rad)", "declared in Pa, a pressure"]),
    ("180mA", "mA/rad", ["mA is a current (A)", "declared in mA/rad, a current per angle (A.rad-1)"]),
    ("3kg", "1", ["plant.x is dimensionless", "kg is a mass"]),
    ("22 stone", "kg", ["unknown unit 'stone'", "SI prefix"]),
    ("22 kg/", "kg", ["a unit is missing at the end"]),
    ("1 m2/s", "m2/(s.Pa0.5)", ["declares by name only", "m2/(s.Pa0.5)"]),
    ("heavy", "kg", ["plant.x = 'heavy': not a number, nor a number with a unit"]),
])
def test_a_unit_that_does_not_fit_is_refused_naming_both(text, unit, words):
    variable, md = _declared(unit)
    with pytest.raises(UnitError) as error:
        in_declared_unit("plant.x", text, variable, md)
    for word in words:
        assert word in str(error.value)


def test_units_parse_by_hand():
    assert parse_unit("mA/(rad.s)").exponents == (("A", 1), ("rad", -1), ("s", -1))
    assert parse_unit("mA/(rad.s)").scale == pytest.approx(1e-3)
    assert parse_unit("N.m").exponents == (("kg", 1), ("m", 2), ("s", -2))
    assert parse_unit("kHz").scale == 1e3 and parse_unit("kHz").exponents == (("s", -1),)
    assert parse_unit("hPa").scale == 100.0  # h is hecto before Pa; 'h' alone is the hour
    assert parse_unit("h").scale == 3600.0 and parse_unit("min").scale == 60.0
    assert split_number_and_unit("1.5e9Pa") == (1.5e9, "Pa")
    assert split_number_and_unit("1e9") == (1e9, "")  # a number in a string is a number
    assert split_number_and_unit("rk4") is None  # a string value (String parameters) stays one


def test_the_command_line_and_scenarios_keep_the_text_until_the_variable_is_known():
    assert parse_sets(["controller.i_max=0.04A", "plant.M=22", "plant.solver=rk4"]) == \
        {"controller": {"i_max": "0.04A"}, "plant": {"M": 22, "solver": "rk4"}}
    sc = scenario_from_dict({"controller": {"i_max": "40 mA"}, "plant": {"theta0": "15 deg"}})
    assert sc.parameters["controller"]["i_max"] == "40 mA"
    # A String variable's text is its value, digits and commas included: nothing reads a unit
    # into it before the variable is known (a ramps trajectory's corner times).
    assert parse_sets(["trajectory.ramp_times=0,1"]) == {"trajectory": {"ramp_times": "0,1"}}
    assert scenario_from_dict({"trajectory": {"ramp_times": "0,1,2"}}).parameters["trajectory"]["ramp_times"] == "0,1,2"


def test_a_unit_that_cannot_be_read_is_refused_once_the_variable_is_known(fmu_dir, scenarios_dir):
    with pytest.raises(ScenarioError, match=r"plant.theta0 = '15 degs': .*unknown unit 'degs'"):
        simulate(scenarios_dir / "sine.toml", overrides={"plant": {"theta0": "15 degs"}}, stop_time=0.01, fmu_dir=fmu_dir)
    with pytest.raises(ScenarioError, match=r"controller.i_max = '40 mA/': .*a unit is missing at the end"):
        simulate(scenarios_dir / "sine.toml", overrides=parse_sets(["controller.i_max=40 mA/"]), stop_time=0.01,
                 fmu_dir=fmu_dir)


def test_a_string_parameter_starting_with_digits_reaches_the_fmu(fmu_dir, scenarios_dir):
    """trajectory.ramp_times = "0,0.1,0.2" (s) through --set, as the Trajectory FMU's own default "0,1" is
    written: the ramps reference reaches its last angle at 0.2 s."""
    sets = parse_sets(["trajectory.shape=ramps", "trajectory.ramp_times=0,0.1,0.2", "trajectory.ramp_angles=15,20,25"])
    run = simulate(scenarios_dir / "sine.toml", overrides=sets, stop_time=0.3, fmu_dir=fmu_dir)
    assert run.complete, run.message
    assert run.parameters["trajectory"]["ramp_times"] == "0,0.1,0.2"


def test_units_reach_the_fmus_through_one_path(fmu_dir, scenarios_dir):
    """--set and scenario values with units: the FMUs report the converted values after
    initialization (the manifest's parameters); the issue's 0.04 (meant as A) is 40 mA only with its unit."""
    sets = parse_sets(["controller.i_max=0.04A", "plant.M=22kg", "plant.Ps=315bar", "plant.beta_e=1.5GPa",
                       "plant.theta0=20deg", "plant.b1=3000mN.m"])
    run = simulate(scenarios_dir / "sine.toml", overrides=sets, stop_time=0.01, fmu_dir=fmu_dir)
    assert run.complete, run.message
    assert run.parameters["controller"]["i_max"] == pytest.approx(40.0)
    assert run.parameters["plant"]["M"] == 22.0
    assert run.parameters["plant"]["Ps"] == pytest.approx(315e5)
    assert run.parameters["plant"]["beta_e"] == pytest.approx(1.5e9)
    assert run.parameters["plant"]["theta0"] == pytest.approx(math.radians(20.0))
    assert run.parameters["plant"]["b1"] == pytest.approx(3.0)  # N.m
    assert run.result["plant.theta"][0] == pytest.approx(math.radians(20.0))
    with pytest.raises(ScenarioError, match="plant.M = '22mA': mA is a current .* declared in kg, a mass"):
        simulate(scenarios_dir / "sine.toml", overrides=parse_sets(["plant.M=22mA"]), stop_time=0.01, fmu_dir=fmu_dir)
    with pytest.raises(ScenarioError, match="plant.theta0 = 'fifteen deg': not a number"):
        simulate(scenarios_dir / "sine.toml", overrides={"plant": {"theta0": "fifteen deg"}}, stop_time=0.01, fmu_dir=fmu_dir)


def test_controller_tc_with_a_unit_is_the_step(fmu_dir, scenarios_dir):
    run = simulate(scenarios_dir / "sine.toml", overrides=parse_sets(["controller.Tc=5ms"]), stop_time=0.01, fmu_dir=fmu_dir)
    assert run.parameters["controller"]["Tc"] == pytest.approx(0.005)
    with pytest.raises(ScenarioError, match="differs from the run's step"):
        simulate(scenarios_dir / "sine.toml", overrides=parse_sets(["controller.Tc=10ms"]), stop_time=0.01, fmu_dir=fmu_dir)


def test_a_campaign_refuses_a_unit_that_does_not_fit_before_its_cluster_starts(fmu_dir, scenarios_dir, tmp_path):
    from orchestrator.campaigns.campaign import run_campaign
    from orchestrator.campaigns.sampling import make_definition

    definition = make_definition(grid=["plant.M=22kg,22mA"])
    with pytest.raises(ScenarioError, match="plant.M = '22mA': mA is a current"):
        run_campaign(scenarios_dir / "sine.toml", [fmu_dir / "SlidingModeController.fmu"], definition, tmp_path / "c",
                     fmu_dir=fmu_dir, scheduler="tcp://127.0.0.1:9")  # never reached
    assert not (tmp_path / "c").exists()


def test_the_quantities_of_run_and_disturbance_take_a_unit():
    """issue 28: `stop_time = "10 s"` was refused with a type message. Worked by hand:
    2 min = 120 s, 5 ms = 0.005 s, 1.5 kN.m = 1500 N.m, 250 ms = 0.25 s."""
    sc = scenario_from_dict({"run": {"stop_time": "2 min", "step": "5 ms", "settle_time": "500ms", "output_interval": "0.1 s"},
                             "disturbance": {"type": "pulse", "start": "1.5 s", "duration": "250 ms",
                                             "magnitude": "1.5 kN.m", "frequency": "2 Hz"}})
    assert (sc.stop_time, sc.step, sc.settle_time, sc.output_interval) == (120.0, pytest.approx(0.005), 0.5, 0.1)
    d = sc.disturbance
    assert (d.start, d.duration, d.magnitude, d.frequency) == (1.5, 0.25, 1500.0, 2.0)
    assert scenario_from_dict({"run": {"stop_time": 12}}).stop_time == 12.0  # a plain number: in s


@pytest.mark.parametrize("data, words", [
    ({"run": {"stop_time": "10 kg"}}, ["run.stop_time = '10 kg'", "kg is a mass", "s, a time"]),
    ({"disturbance": {"type": "step", "magnitude": "200 N"}}, ["disturbance.magnitude = '200 N'", "a force", "N.m"]),
    ({"disturbance": {"type": "sine", "frequency": "2 s"}}, ["disturbance.frequency = '2 s'", "Hz"]),
    ({"run": {"step": True}}, ["run.step: expected a number in s or a text with a unit", "got bool"]),
    ({"run": {"stop_time": "ten s"}}, ["run.stop_time = 'ten s': not a number"]),
    ({"run": {"stop_time": "-3 s"}}, ["run.stop_time: -3.0 must be a positive finite number"]),
])
def test_a_run_or_disturbance_quantity_in_the_wrong_unit_is_refused_naming_the_unit(data, words):
    with pytest.raises(ScenarioError) as error:
        scenario_from_dict(data)
    for word in words:
        assert word in str(error.value)


def test_a_campaigns_laws_and_grid_are_converted_before_sampling():
    """sampling.in_declared_units with a parameter declared in kg: normal(22kg,500g) is
    normal(22, 0.5) (the std as a difference), uniform(20000g,30kg) is uniform(20, 30); a grid of
    22kg and 22000g is one value twice (refused); a law with a unit is not sampled unconverted."""
    from orchestrator.campaigns.sampling import CampaignError, generate_samples, in_declared_units, make_definition
    from orchestrator.core.units import in_unit

    definition = make_definition(4, ["plant.M=normal(22kg,500g)", "plant.m=uniform(20000g,30kg)"], ["plant.b1=1kg,2"])
    with pytest.raises(CampaignError, match="bounds with a unit are sampled in the declared unit"):
        generate_samples(definition)
    converted = in_declared_units(definition, lambda key, text: in_unit(key, text, "kg"))
    assert [(v.a, v.b) for v in converted.vary] == [(22.0, 0.5), (20.0, 30.0)]
    assert converted.grid[0].values == [1.0, 2]
    twice = make_definition(grid=["plant.M=22kg,22000g"])
    with pytest.raises(CampaignError, match="'22kg' and '22000g' are the same value, 22.0 in its declared unit"):
        in_declared_units(twice, lambda key, text: in_unit(key, text, "kg"))

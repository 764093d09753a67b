"""experiments/plan_benchmark.py: a finished map's rows are read back only where they are what
the new command would compute."""
import importlib.util
from pathlib import Path

SCRIPT = Path(__file__).resolve().parents[1] / "experiments" / "plan_benchmark.py"


def load():
    spec = importlib.util.spec_from_file_location("plan_benchmark", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_a_finished_map_is_reused_only_where_the_agent_cap_changes_nothing():
    pb = load()
    key = {"scenarios": 16, "preset": "planner", "max_agents": 50000}
    rows = [{"peak_population": 3000, "capped_step": None}, {"peak_population": 41000, "capped_step": None}]
    done = {"config": {**key, "max_agents": None}, "rows": rows}
    assert pb.reusable({"config": key, "rows": rows}, key)             # the same config
    assert pb.reusable(done, key)                                        # uncapped, no run past the cap
    assert not pb.reusable(done, {**key, "max_agents": 20000})           # a run passes the new cap
    capped = {"config": key, "rows": rows[:1] + [{"peak_population": 50001, "capped_step": 900}]}
    assert not pb.reusable(capped, {**key, "max_agents": None})          # its capped run would go on
    assert not pb.reusable(done, {**key, "scenarios": 4})                # another sample
    assert not pb.reusable(None, key)

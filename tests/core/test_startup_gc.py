"""core.startup_gc: the command line's imports run without the garbage collector, whose state comes back, and
what was alive is frozen (later full passes skip it); garbage made afterwards is still collected."""
import gc
import os
import subprocess
import sys

import pytest

from htd_refine.core.startup_gc import imports_without_gc


@pytest.fixture
def restore_gc():
    was = gc.isenabled()
    yield
    gc.unfreeze()
    (gc.enable if was else gc.disable)()


def test_collector_off_inside_restored_after_and_objects_frozen(restore_gc):
    gc.enable()
    frozen = gc.get_freeze_count()
    with imports_without_gc():
        assert not gc.isenabled()
        keep = [[i] for i in range(1000)]  # tracked objects alive at the end of the block
    assert gc.isenabled()
    assert gc.get_freeze_count() >= frozen + len(keep)
    gc.disable()
    with imports_without_gc():
        pass
    assert not gc.isenabled()  # a collector that was off stays off


def test_state_restored_when_the_block_raises(restore_gc):
    gc.enable()
    with pytest.raises(KeyboardInterrupt), imports_without_gc():
        raise KeyboardInterrupt
    assert gc.isenabled()


def test_garbage_made_after_is_collected(restore_gc):
    with imports_without_gc():
        pass

    class Cycle:
        pass

    a = Cycle()
    a.self = a
    del a
    assert gc.collect() >= 1


def test_the_program_imports_torch_with_the_collector_off():
    """``python -m htd_refine refine`` (an error path: the missing input is named, exit code 2): the collector is
    off while torch is imported and on again with torch's objects frozen when the command runs."""
    prog = (
        "import gc, sys\n"
        "import htd_refine.cli as cli\n"
        "orig, parse = cli._import_torch_holding_ctrl_c, cli.build_parser\n"
        "def spy():\n"
        "    print('on during the import:', gc.isenabled()); orig()\n"
        "cli._import_torch_holding_ctrl_c = spy\n"
        "import htd_refine.commands.refine as refine\n"
        "run = refine.run\n"
        "def run_spy(args):\n"
        "    print('on when the command runs:', gc.isenabled(), 'frozen:', gc.get_freeze_count() > 10000)\n"
        "    return run(args)\n"
        "refine.run = run_spy\n"
        "sys.argv = ['htd-refine', 'refine', 'missing.npz', '-o', 'out.npz']\n"
        "sys.exit(cli.main())\n"
    )
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(p for p in sys.path if p)}
    r = subprocess.run([sys.executable, "-c", prog], env=env, capture_output=True, text=True, timeout=300)
    assert r.returncode == 2 and "missing.npz" in r.stderr, r.stderr[-2000:]
    assert "on during the import: False" in r.stdout, r.stdout
    assert "on when the command runs: True frozen: True" in r.stdout, r.stdout

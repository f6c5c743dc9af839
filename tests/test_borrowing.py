"""The borrowing kernels (``njit(borrow=True)``: compiled without numba's reference counting)
keep the rules of :func:`mas_quant_env._compile.njit`: none returns a reference, borrowing is
always marked, the hot loops borrow, and every path leaves numba's allocation counts balanced."""

from __future__ import annotations

import gc
import json
import os
import subprocess
import sys

import numpy as np
import pytest
from numba.core.runtime import _nrt_python, rtsys

from mas_quant_env import KFilterBackstepping, Scenario
from mas_quant_env.closed_loop import simulate
from mas_quant_env.consensus_tracking_v0 import parallel_env
from mas_quant_env.core import PARALLEL_MIN_BATCH, BatchedSystem
from mas_quant_env.engine import TrackingBatch
from mas_quant_env.options import EnvOptions
from mas_quant_env.vec_env import ConsensusVecEnv

# the paths with a borrowing kernel: the env's and the core's step, serial (which Python calls,
# and which borrows) and threaded (which calls the serial one per chunk), with the borrowing
# block physics below; the faithful closed loop and the K-filter as a policy
PATHS = {
    "steps": """
from mas_quant_env.consensus_tracking_v1 import parallel_env
from mas_quant_env.core import BatchedSystem
env = parallel_env()
env.reset(seed=0)
env.step({a: env.action_space(a).sample() for a in env.agents})
BatchedSystem(env.scenario, 2).step(np.zeros((2, env.scenario.n_agents)))
from mas_quant_env.core import PARALLEL_MIN_BATCH as B
from mas_quant_env.gym_vector_env import ConsensusTrackingVectorEnv
venv = ConsensusTrackingVectorEnv(num_envs=B)
venv.reset(seed=0)
venv.step(np.zeros(venv.action_space.shape, dtype=np.float32))
BatchedSystem(env.scenario, B).step(np.zeros((B, env.scenario.n_agents)))
""",
    "controllers": """
from mas_quant_env import KFilterBackstepping, Scenario
from mas_quant_env.closed_loop import simulate
from mas_quant_env.vec_env import ConsensusVecEnv
venv = ConsensusVecEnv(batch_size=2, u_max=None)
venv.reset()
KFilterBackstepping.practical(venv.scenario).act(venv)
sc = Scenario.paper()
simulate(sc, KFilterBackstepping.paper(sc, tau=6.0), horizon=0.01)
""",
}
#: the loops that must count no references, and the entry points above them (which allocate,
#: and so count references)
HOT_LOOPS = {
    "steps": ({"advance_block", "env_step", "batch_step"}, {"env_step_parallel", "batch_step_parallel"}),
    "controllers": ({"run_copies", "policy_copies"}, {"policy_kernel"}),
}
#: the threaded step kernels, which count references but take their KernelArgs' groups on loan:
#: {name: its number of arguments}. They call the serial ones with each chunk's own Lanes,
#: whose arrays are counted once per chunk
ON_LOAN = {"steps": {"env_step_parallel": 5, "batch_step_parallel": 6}}
# then every overload the run compiled: name, whether it counts references, its return type,
# whether that holds a reference (an array, a view, a tuple or an optional holding one),
# whether the function is marked borrow=True, and the references its own machine code counts
# (calls of NRT_incref in its optimized LLVM IR, callees inlined)
REPORT = """
from numba.core.registry import CPUDispatcher

def increfs(cres):
    for f in cres.library.get_llvm_str().split("\\ndefine ")[1:]:
        if f"@{cres.fndesc.mangled_name}(" in f.split("{")[0]:
            return f.count("call void @NRT_incref(")
    return None

rows = []
for name, mod in sorted(sys.modules.items()):
    if name.startswith("mas_quant_env"):
        for attr, d in sorted(vars(mod).items()):
            if isinstance(d, CPUDispatcher) and d.py_func.__module__ == name:
                for cres in d.overloads.values():
                    rt = cres.signature.return_type
                    holds = cres.target_context.data_model_manager[rt].contains_nrt_meminfo()
                    marked = d.targetoptions.get("_nrt") is False
                    rows.append([attr, cres.target_context.enable_nrt, str(rt), holds, marked, increfs(cres)])
print(json.dumps(rows))
"""


@pytest.fixture(scope="module", params=list(PATHS))
def compiled(request, tmp_path_factory):
    """(paths, overloads) of a fresh run of ``PATHS[paths]`` (about 30 s for the steps with
    their threaded kernels, 50 s for the controllers): with an empty cache, numba compiles each
    callee for its first caller."""
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path_factory.mktemp("numba-cache"))}
    code = "import json, sys\nimport numpy as np\n" + PATHS[request.param] + REPORT
    r = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stderr[-3000:]
    return request.param, json.loads(r.stdout.splitlines()[-1])


def test_no_borrowing_function_returns_a_reference(compiled):
    _, overloads = compiled
    assert [row for row in overloads if not row[1] and row[3]] == []
    assert any(row[3] for row in overloads if row[1])  # the check sees references where they are


def test_borrowing_is_marked_never_inherited(compiled):
    """Every overload of a ``borrow=True`` function borrows, and every borrowing overload is of
    one: none borrows only because its first caller did."""
    _, overloads = compiled
    assert [row for row in overloads if row[4] and row[1]] == []
    assert [row for row in overloads if not row[1] and not row[4]] == []


def test_the_hot_loops_count_no_references(compiled):
    paths, overloads = compiled
    loops, entries = HOT_LOOPS[paths]
    assert loops <= {name for name, nrt, *_ in overloads if not nrt}
    assert entries <= {name for name, nrt, *_ in overloads if nrt}


def test_the_threaded_steps_take_their_groups_on_loan(compiled):
    """The threaded step kernels count references only of their own arguments (at most one
    each), not of the 46 arrays in their KernelArgs."""
    paths, overloads = compiled
    if paths not in ON_LOAN:
        pytest.skip(f"no step kernel on the {paths} path")
    counts = [(name, n) for name, *_, n in overloads if name in ON_LOAN[paths]]
    assert {name for name, _ in counts} == set(ON_LOAN[paths])
    assert all(n <= ON_LOAN[paths][name] for name, n in counts), counts


def _allocations(run) -> tuple[int, int, int, int]:
    """``run()`` twice (the first compiles or loads); the blocks allocated and freed and the
    meminfos allocated and freed through numba's runtime in the second."""
    was_on = _nrt_python.memsys_stats_enabled()
    _nrt_python.memsys_enable_stats()
    gc.collect()
    gc.disable()  # no collection of earlier garbage inside the window
    try:
        run()
        before = rtsys.get_allocation_stats()
        run()
        after = rtsys.get_allocation_stats()
    finally:
        gc.enable()
        if not was_on:
            _nrt_python.memsys_disable_stats()
    return (
        after.alloc - before.alloc,
        after.free - before.free,
        after.mi_alloc - before.mi_alloc,
        after.mi_free - before.mi_free,
    )


def _balanced(run) -> None:
    """The second ``run()`` allocates and frees as many blocks and meminfos through numba's
    runtime. This finds a leaked reference (a block never freed); a reference released twice
    frees early and still balances, which the return-type check above prevents."""
    alloc, free, mi_alloc, mi_free = _allocations(run)
    assert alloc > 0  # the path goes through numba's runtime
    assert (alloc, mi_alloc) == (free, mi_free)


def test_the_single_copy_step_allocates_nothing():
    """Through numba's runtime, so it cannot leak there: the serial step borrows everything,
    its actions too (numba unboxes an array for a borrowing function without a meminfo)."""
    env = parallel_env()
    env.reset(seed=0)
    rng = np.random.default_rng(0)

    def run():
        for _ in range(200):
            env.step({a: rng.uniform(-1, 1, 1).astype(np.float32) for a in env.agents})

    assert _allocations(run) == (0, 0, 0, 0)


@pytest.mark.parametrize("batch_size", [2, PARALLEL_MIN_BATCH])  # the serial and the threaded kernels
def test_the_steps_keep_no_reference(batch_size):
    """A step kernel takes its KernelArgs as the address of its table, without a reference
    taken or left behind on the KernelArgs, the address or the arrays."""
    batch = TrackingBatch(Scenario.paper(), batch_size, EnvOptions())
    batch.reset()
    system = BatchedSystem(Scenario.paper(), batch_size)
    zeros = np.zeros((batch_size, batch.n_agents))
    batch.step(zeros)
    system.step(zeros)
    args = batch._kernel_args, system._step_args
    held = [batch.system.x, system.x, *args, *(a._address for a in args)]
    counts = [sys.getrefcount(obj) for obj in held]
    for _ in range(5):
        batch.step(zeros)
        system.step(zeros)
    assert [sys.getrefcount(obj) for obj in held] == counts


@pytest.mark.parametrize("batch_size", [4, 256])  # the serial and the threaded kernel
def test_the_batched_step_and_the_policy_free_what_they_allocate(batch_size):
    venv = ConsensusVecEnv(batch_size=batch_size, u_max=None)
    venv.reset()
    ctrl = KFilterBackstepping.practical(venv.scenario)

    def run():
        for _ in range(20):
            venv.step(ctrl.act(venv))

    _balanced(run)


def test_the_closed_loop_frees_what_it_allocates():
    sc = Scenario.paper()
    _balanced(lambda: simulate(sc, KFilterBackstepping.paper(sc, tau=6.0), horizon=0.05, batch_size=2))

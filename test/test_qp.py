"""The structured QP layer: HPIPM direct (both builds) and casadi's conic against a numpy KKT
reference, active bounds, failure statuses, misuse errors and coexistence in one process."""
from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from aphi_base.errors import ConfigError, SolverBuildError
from aphi_control.core.qp import OcpQp, QpStatus, find_hpipm, make_qp_solver
from aphi_control.core.qp.vendor import cpu_has_avx2_fma

N, NX, NU = 10, 21, 6
IDXBX = np.arange(12, 18)
NBX = IDXBX.size


def _avx2_available() -> bool:
    try:
        find_hpipm("avx2")
    except SolverBuildError:
        return False
    return True


AVX2 = _avx2_available()
CPU_AVX2 = cpu_has_avx2_fma()
NO_AVX2 = "hardware: this CPU lacks avx2/fma (the AVX2 HPIPM cannot run here)"
assert AVX2 or not CPU_AVX2, "the CPU has avx2/fma but the AVX2 HPIPM is not vendored (make venv vendors it)"
BUILDS = ["generic", pytest.param("avx2", marks=pytest.mark.skipif(not AVX2, reason=NO_AVX2))]


def random_qp(seed: int, ng: int = 0, active: bool = False) -> OcpQp:
    """A well-posed random OCP QP shaped like the NMPC's (non-symmetric A, B, S, C, D)."""
    rng = np.random.default_rng(seed)
    qp = OcpQp.zeros(N, NX, NU, IDXBX, ng)
    qp.A[:] = np.eye(NX) + 0.1 * rng.standard_normal((N, NX, NX))
    qp.B[:] = 0.3 * rng.standard_normal((N, NX, NU))
    qp.b[:] = 0.1 * rng.standard_normal((N, NX))
    for k in range(N + 1):
        M = rng.standard_normal((NX + NU, NX + NU))
        H = M @ M.T / (NX + NU) + 0.5 * np.eye(NX + NU)
        qp.Q[k] = H[:NX, :NX]
        if k < N:
            qp.S[k] = H[NX:, :NX]
            qp.R[k] = H[NX:, NX:]
    scale = 20.0 if active else 1.0
    qp.q[:] = scale * rng.standard_normal((N + 1, NX))
    qp.r[:] = scale * rng.standard_normal((N, NU))
    qp.x0[:] = (0.1 if active else 1.0) * rng.standard_normal(NX)
    qp.C[:] = 0.2 * rng.standard_normal((N, ng, NX))
    qp.D[:] = rng.standard_normal((N, ng, NU))
    if active:
        qp.lbu[:], qp.ubu[:] = -0.5, 0.4
        qp.lbx[:], qp.ubx[:] = -1.0, 1.2
        qp.lg[:], qp.ug[:] = -1.0, 0.8
    else:  # finite but far away: exercises the bound setters, never active
        qp.lbu[:], qp.ubu[:] = -1e3, 1e3
        qp.lbx[:], qp.ubx[:] = -1e3, 1e3
        qp.lg[:], qp.ug[:] = -1e4, 1e4
        qp.lbx[:, 0] = -np.inf  # one-sided bounds through HPIPM's masks
        qp.ug[:, :1] = np.inf
    return qp


def kkt_reference(qp: OcpQp):
    """Solve the equality-constrained QP (inequalities dropped) by one dense KKT solve.

    z = [u_0, x_1, u_1, ..., x_N]; stationarity H z + g + G' nu = 0 with rows
    G z = A_k x_k + B_k u_k - x_{k+1} = -b_k (x_0 = x0 moved to the right-hand side).
    """
    nz, nc = N * NU + N * NX, N * NX
    ou = [0] + [NU + (k - 1) * (NX + NU) + NX for k in range(1, N)]
    ox = [None] + [NU + (k - 1) * (NX + NU) for k in range(1, N + 1)]
    H, g = np.zeros((nz, nz)), np.zeros(nz)
    G, c = np.zeros((nc, nz)), np.zeros(nc)
    for k in range(N + 1):
        if k < N:
            u = slice(ou[k], ou[k] + NU)
            H[u, u] = qp.R[k]
            g[u] = qp.r[k]
        if k > 0:
            x = slice(ox[k], ox[k] + NX)
            H[x, x] = qp.Q[k]
            g[x] = qp.q[k]
            if k < N:
                H[u, x] = qp.S[k]
                H[x, u] = qp.S[k].T
    g[0:NU] += qp.S[0] @ qp.x0
    for k in range(N):
        rows = slice(k * NX, (k + 1) * NX)
        G[rows, ou[k]:ou[k] + NU] = qp.B[k]
        G[rows, ox[k + 1]:ox[k + 1] + NX] = -np.eye(NX)
        if k > 0:
            G[rows, ox[k]:ox[k] + NX] = qp.A[k]
            c[rows] = -qp.b[k]
        else:
            c[rows] = -(qp.A[0] @ qp.x0 + qp.b[0])
    K = np.block([[H, G.T], [G, np.zeros((nc, nc))]])
    sol = np.linalg.solve(K, np.concatenate([-g, c]))
    z, nu = sol[:nz], sol[nz:]
    x = np.vstack([qp.x0] + [z[ox[k]:ox[k] + NX] for k in range(1, N + 1)])
    u = np.vstack([z[ou[k]:ou[k] + NU] for k in range(N)])
    return x, u, nu.reshape(N, NX)


@pytest.fixture(scope="module")
def solvers():
    """Solvers shared by the module (all in this process), built on first use and keyed
    (kind, ng) for the default mode "speed_abs" or (kind, ng, mode)."""
    cache = {}

    class Pool(dict):
        def __missing__(self, key):
            kind, ng, mode = (key + ("speed_abs",))[:3]
            opts = {"mode": mode}
            if kind != "conic":
                opts["build"] = kind
            solver = make_qp_solver("conic" if kind == "conic" else "direct",
                                    N, NX, NU, IDXBX, ng, **opts)
            self[key] = solver
            return solver

    return Pool(cache)


def _solve(solver, qp):
    return solver.solve(qp).copy()


@pytest.mark.parametrize("ng", [0, 6])
@pytest.mark.parametrize("kind", ["conic", *BUILDS])
def test_inactive_bounds_match_the_kkt_reference(solvers, kind, ng):
    qp = random_qp(seed=10 + ng, ng=ng)
    x_ref, u_ref, pi_ref = kkt_reference(qp)
    sol = _solve(solvers[kind, ng], qp)
    assert sol.status == 0, sol.status_name
    np.testing.assert_allclose(sol.x, x_ref, rtol=0, atol=1e-8)
    np.testing.assert_allclose(sol.u, u_ref, rtol=0, atol=1e-8)
    np.testing.assert_allclose(sol.pi, pi_ref, rtol=0, atol=1e-7 * max(1, np.abs(pi_ref).max()))
    assert np.array_equal(sol.x[0], qp.x0)


@pytest.mark.parametrize("ng", [0, 6])
@pytest.mark.parametrize("build", BUILDS)
def test_active_bounds_direct_equals_conic_and_bounds_hold(solvers, build, ng):
    """Mode "speed" (relative residuals checked); in "speed_abs" only mu <= tol is checked and
    the active-set solution is accurate to about 1e-5 only (next test)."""
    qp = random_qp(seed=20 + ng, ng=ng, active=True)
    ref = _solve(solvers["conic", ng, "speed"], qp)
    sol = _solve(solvers[build, ng, "speed"], qp)
    assert ref.status == 0 and sol.status == 0, (ref.status_name, sol.status_name)
    assert sol.iterations > 0
    np.testing.assert_allclose(sol.u, ref.u, rtol=0, atol=1e-6)
    np.testing.assert_allclose(sol.x, ref.x, rtol=0, atol=1e-6)
    np.testing.assert_allclose(sol.pi, ref.pi, rtol=0, atol=1e-5)
    tol = 1e-7
    assert np.all(sol.u >= qp.lbu - tol) and np.all(sol.u <= qp.ubu + tol)
    xb = sol.x[1:, IDXBX]
    assert np.all(xb >= qp.lbx - tol) and np.all(xb <= qp.ubx + tol)
    active = np.isclose(sol.u, qp.lbu, atol=1e-6) | np.isclose(sol.u, qp.ubu, atol=1e-6)
    x_active = np.isclose(xb, qp.lbx, atol=1e-6) | np.isclose(xb, qp.ubx, atol=1e-6)
    assert active.sum() >= 5 and x_active.sum() >= 1  # the bounds really are active
    if ng:
        gk = np.einsum("kgx,kx->kg", qp.C, sol.x[:-1]) + np.einsum("kgu,ku->kg", qp.D, sol.u)
        assert np.all(gk >= qp.lg - tol) and np.all(gk <= qp.ug + tol)
        assert (np.isclose(gk, qp.lg, atol=1e-6) | np.isclose(gk, qp.ug, atol=1e-6)).sum() >= 1


@pytest.mark.parametrize("ng", [0, 6])
@pytest.mark.parametrize("kind", ["conic", *BUILDS])
def test_active_bounds_in_speed_abs_mode_are_close(solvers, kind, ng):
    qp = random_qp(seed=20 + ng, ng=ng, active=True)
    ref = _solve(solvers["conic", ng, "robust"], qp)
    sol = _solve(solvers[kind, ng], qp)
    assert ref.status == 0 and sol.status == 0
    np.testing.assert_allclose(sol.u, ref.u, rtol=0, atol=3e-5)


@pytest.mark.skipif(not AVX2, reason=NO_AVX2)
@pytest.mark.parametrize("ng", [0, 6])
def test_avx2_and_generic_builds_agree_in_one_process(solvers, ng):
    assert solvers["avx2", ng].blas == "avx2" and solvers["generic", ng].blas == "generic"
    assert "HASWELL" in solvers["avx2", ng].info and "GENERIC" in solvers["generic", ng].info
    for seed in range(3):
        qp = random_qp(seed=30 + seed, ng=ng)
        a = _solve(solvers["avx2", ng], qp)
        g = _solve(solvers["generic", ng], qp)
        assert a.status == g.status == 0
        np.testing.assert_allclose(a.u, g.u, rtol=0, atol=1e-12)
        qp = random_qp(seed=30 + seed, ng=ng, active=True)
        a = _solve(solvers["avx2", ng, "robust"], qp)
        g = _solve(solvers["generic", ng, "robust"], qp)
        assert a.status == g.status == 0
        np.testing.assert_allclose(a.u, g.u, rtol=0, atol=1e-8)
        np.testing.assert_allclose(a.x, g.x, rtol=0, atol=1e-8)


@pytest.mark.skipif(not AVX2, reason=NO_AVX2)
def test_avx2_loaded_before_casadi_conic_in_a_fresh_process():
    """The load order that segfaulted with two libhpipm.so of one soname: AVX2 first.  Mode
    "speed" on both: its relative residuals make the two agree to 1e-6 on an active QP (in
    "speed_abs" they agree to about 1e-5 only: 2.0e-6 on an AMD EPYC, see the tests above)."""
    code = textwrap.dedent(f"""
        import numpy as np, sys
        sys.path.insert(0, {os.path.dirname(__file__)!r})
        from test_qp import random_qp, N, NX, NU, IDXBX
        from aphi_control.core.qp import make_qp_solver
        qp = random_qp(seed=5, ng=6, active=True)
        d = make_qp_solver("direct", N, NX, NU, IDXBX, 6, build="avx2", mode="speed")
        a = d.solve(qp).copy()
        c = make_qp_solver("conic", N, NX, NU, IDXBX, 6, mode="speed")
        b = c.solve(qp).copy()
        a2 = d.solve(qp).copy()
        maps = open("/proc/self/maps").read()
        assert "libhpavx.so" in maps and "casadi/libhpipm.so" in maps
        assert a.status == b.status == a2.status == 0
        assert np.abs(a.u - b.u).max() < 1e-6 and np.array_equal(a.u, a2.u)
        print("OK")
    """)
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0 and "OK" in proc.stdout, proc.stderr[-2000:]


@pytest.mark.parametrize("kind", ["conic", *BUILDS])
def test_nan_and_infeasible_data_give_a_status_and_the_solver_recovers(solvers, kind):
    solver = solvers[kind, 6]
    good = random_qp(seed=40, ng=6, active=True)
    ref = _solve(solver, good)
    assert ref.status == 0

    bad = good.copy()
    bad.A[3, 2, 5] = np.nan
    assert _solve(solver, bad).status != 0

    bad = good.copy()
    bad.q[4, 1] = np.nan
    assert _solve(solver, bad).status != 0

    bad = good.copy()
    bad.lbu[2, 1], bad.ubu[2, 1] = 1.0, -1.0
    res = _solve(solver, bad)
    assert res.status == QpStatus.BAD_BOUNDS and np.all(np.isnan(res.u))

    bad = good.copy()  # consistent boxes, contradictory general constraint: infeasible QP
    bad.D[0] = 0.0
    bad.C[0] = 0.0
    bad.lg[0], bad.ug[0] = 1.0, 2.0
    assert _solve(solver, bad).status != 0

    again = _solve(solver, good)
    assert again.status == 0
    np.testing.assert_allclose(again.u, ref.u, rtol=0, atol=1e-9)


@pytest.mark.parametrize("build", BUILDS)
def test_in_place_updates_and_warm_start(build):
    solver = make_qp_solver("direct", N, NX, NU, IDXBX, 6, build=build, warm_start=True,
                            mode="speed")
    for seed in range(3):
        src = random_qp(seed=50 + seed, ng=6, active=True)
        for name in OcpQp.FLOAT_FIELDS:  # the caller's pattern: overwrite in place
            getattr(solver.qp, name)[...] = getattr(src, name)
        sol = solver.solve()
        cold = make_qp_solver("direct", N, NX, NU, IDXBX, 6, build=build,
                              mode="speed").solve(src)
        assert sol.status == cold.status == 0
        np.testing.assert_allclose(sol.u, cold.u, rtol=0, atol=1e-7)
    solver.qp.B = np.ascontiguousarray(solver.qp.B * 0.5)  # a replaced array is re-bound
    src.B[...] = solver.qp.B
    np.testing.assert_allclose(solver.solve().u,
                               make_qp_solver("direct", N, NX, NU, IDXBX, 6, build=build,
                                              mode="speed").solve(src).u, atol=1e-7)


def test_factory_rejects_unknown_kind_and_options():
    with pytest.raises(ConfigError, match="direct, conic"):
        make_qp_solver("qpoases", N, NX, NU, IDXBX)
    with pytest.raises(ConfigError, match="mode"):
        make_qp_solver("direct", N, NX, NU, IDXBX, mode="fastest")
    with pytest.raises(ConfigError, match="max_iter"):
        make_qp_solver("conic", N, NX, NU, IDXBX, max_iter=0)
    with pytest.raises(ConfigError, match="iter_max"):
        make_qp_solver("direct", N, NX, NU, IDXBX, iter_max=10)
    with pytest.raises(ConfigError, match="idxbx"):
        make_qp_solver("direct", N, NX, NU, [3, 3])


@pytest.mark.parametrize("kind", ["conic", "generic"])
def test_shape_mismatch_raises_value_error_naming_the_array(solvers, kind):
    solver = solvers[kind, 6]
    qp = random_qp(seed=60, ng=6)
    qp.S = np.zeros((N, NX, NU))  # transposed shape
    with pytest.raises(ValueError, match=r"OcpQp\.S: shape"):
        solver.solve(qp)
    qp = random_qp(seed=60, ng=6)
    qp.lbx = np.zeros((N, NBX), dtype=np.float32)
    with pytest.raises(ValueError, match=r"OcpQp\.lbx: dtype"):
        solver.solve(qp)
    qp = random_qp(seed=60, ng=6)
    qp.Q = np.asfortranarray(qp.Q)
    with pytest.raises(ValueError, match=r"OcpQp\.Q: not C-contiguous"):
        solver.solve(qp)
    with pytest.raises(ValueError, match=r"OcpQp\.C: shape"):
        solver.solve(random_qp(seed=60, ng=0))
    assert solver.solve(random_qp(seed=60, ng=6)).status == 0  # still usable


def test_generic_build_is_forced_by_the_environment(monkeypatch):
    monkeypatch.setenv("APHI_HPIPM_BUILD", "generic")
    assert find_hpipm().name == "generic"
    assert make_qp_solver("direct", 2, 3, 1, [0]).blas == "generic"
    monkeypatch.setenv("APHI_HPIPM_BUILD", "fastest")
    with pytest.raises(ConfigError, match="APHI_HPIPM_BUILD"):
        find_hpipm()


def test_soname_rename_is_an_in_place_round_trip(tmp_path):
    from aphi_control.core.qp.vendor import _rename_dynamic_strings, generic_build

    src = os.path.join(generic_build().lib_dir, "libhpipm.so")
    lib = tmp_path / "libhpipm.so"
    original = open(src, "rb").read()
    lib.write_bytes(original)
    assert _rename_dynamic_strings(lib, {"libhpipm.so": "libhpxyz.so"}) == {
        "libhpipm.so": "libhpxyz.so"}
    patched = lib.read_bytes()
    assert len(patched) == len(original) and b"libhpxyz.so\0" in patched
    assert _rename_dynamic_strings(lib, {"libhpxyz.so": "libhpipm.so"})
    assert lib.read_bytes() == original
    with pytest.raises(SolverBuildError, match="lengths differ"):
        _rename_dynamic_strings(lib, {"libhpipm.so": "libhpipm2.so"})


@pytest.mark.parametrize("mode", ["speed_abs", "speed"])
@pytest.mark.parametrize("build", BUILDS)
def test_without_multipliers_the_primal_solution_is_unchanged(build, mode):
    """``multipliers=False`` (what the RTI uses): x and u equal to the bit, pi NaN."""
    with_pi = make_qp_solver("direct", N, NX, NU, IDXBX, 6, build=build, mode=mode)
    without = make_qp_solver("direct", N, NX, NU, IDXBX, 6, build=build, mode=mode, multipliers=False)
    for seed, active in ((70, False), (71, True)):
        qp = random_qp(seed=seed, ng=6, active=active)
        a, b = _solve(with_pi, qp), _solve(without, qp)
        assert a.status == b.status == 0 and a.iterations == b.iterations
        np.testing.assert_array_equal(a.x, b.x)
        np.testing.assert_array_equal(a.u, b.u)
        assert np.all(np.isfinite(a.pi)) and np.all(np.isnan(b.pi))
    with pytest.raises(ConfigError, match="multipliers"):
        make_qp_solver("direct", N, NX, NU, IDXBX, multipliers=1)


@pytest.mark.parametrize("build", BUILDS)
def test_screening_keeps_the_unconstrained_optimum_or_runs_the_ipm(build):
    """``screen=True`` (the extensions' RTI): with every bound and row inactive the QP's exact optimum
    (the KKT reference, 0 IPM iterations, no slack); with active ones the IPM's solution, bounds held."""
    plain = make_qp_solver("direct", N, NX, NU, IDXBX, 6, build=build)
    screened = make_qp_solver("direct", N, NX, NU, IDXBX, 6, build=build, screen=True)
    soft = make_qp_solver("direct", N, NX, NU, IDXBX, 6, build=build, screen=True, soft=True)
    soft.soft.zl[:] = soft.soft.zu[:] = 1.0
    qp = random_qp(seed=80, ng=6)
    x_ref, u_ref, _ = kkt_reference(qp)
    for solver in (screened, soft):
        sol = _solve(solver, qp)
        assert sol.status == 0 and sol.iterations == 0
        np.testing.assert_allclose(sol.x, x_ref, rtol=0, atol=1e-10)
        np.testing.assert_allclose(sol.u, u_ref, rtol=0, atol=1e-10)
    assert np.all(soft.slack_lower == 0.0) and np.all(soft.slack_upper == 0.0)
    active = random_qp(seed=81, ng=6, active=True)
    a, b = _solve(plain, active), _solve(screened, active)
    assert a.status == b.status == 0 and b.iterations == a.iterations > 0
    np.testing.assert_array_equal(a.x, b.x)  # the same IPM (cold start) on the same packed QP
    assert np.all(b.u >= active.lbu - 1e-9) and np.all(b.u <= active.ubu + 1e-9)
    with pytest.raises(ConfigError, match="screen"):
        make_qp_solver("direct", N, NX, NU, IDXBX, screen=1)


def test_rti_kernel_struct_mirror_matches_the_c_layout():
    from aphi_control.core.qp import rti_kernel

    lib = rti_kernel.load_kernel()  # raises SolverBuildError on any mismatch
    names = lib.aphi_rti_fields().decode().rstrip(",").split(",")
    assert names == [name for name, _ in rti_kernel._RtiData._fields_]


def test_cache_key_follows_the_c_sources(tmp_path, monkeypatch):
    """A changed C source compiles into a new cache entry, and both extensions hash the text of
    their own source files (so an edited .c is never served from a stale cache)."""
    from aphi_control.core.qp import codegen
    from aphi_control.core.qp import hpipm_direct, rti_kernel

    monkeypatch.setenv("APHI_CACHE_DIR", str(tmp_path))
    one = codegen.compile_shared_library({"f.c": "int f(void) { return 1; }\n"}, tag="aphi_test")
    two = codegen.compile_shared_library({"f.c": "int f(void) { return 2; }\n"}, tag="aphi_test")
    assert one != two and one.is_file() and two.is_file()
    assert codegen.compile_shared_library({"f.c": "int f(void) { return 1; }\n"}, tag="aphi_test") == one

    class Stop(Exception):
        pass

    def capture(sources, **kwargs):
        seen.update(sources)
        raise Stop

    for module, entry, args, name in (
            (rti_kernel, rti_kernel.load_kernel, (), "rti_kernel.c"),
            (hpipm_direct, hpipm_direct.load_extension, (find_hpipm("generic"),), "hpipm_direct.c")):
        seen = {}
        monkeypatch.setattr(module, "compile_shared_library", capture)
        with pytest.raises(Stop):
            entry.__wrapped__(*args)  # past the per-process lru_cache
        source = (module._SOURCE.parent / name).read_text()
        assert list(seen.values()) == [source]

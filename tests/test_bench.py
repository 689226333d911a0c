"""isph bench: what it reports (counts and ratios), not how fast it is."""


def test_scaling_table_ratios():
    from app.bench import scaling_table
    rows = [dict(n_fluid=1000, ms_per_step=10.0, cg_iterations=50.0),
            dict(n_fluid=4000, ms_per_step=48.0, cg_iterations=75.0)]
    out = scaling_table(rows).splitlines()
    last = out[-1].split()
    # particle ratio 4, time ratio 4.8, time per particle 1.2, iteration ratio 1.5
    assert [float(v) for v in last[3:]] == [4.0, 4.8, 1.2, 1.5]


def test_bench_case_reports_counts(ti_debug):
    from app.bench import PHASES, bench_case
    r = bench_case(0.05, steps=2, warmup=1)
    assert r["n_fluid"] == 93 * 5 and r["steps"] == 2
    assert r["cg_iterations"] > 0 and r["particle_steps_per_s"] > 0
    assert set(r["phase_ms"]) == set(PHASES)
    assert sum(r["phase_ms"].values()) <= r["ms_per_step"] * 1.01


def test_variant_table_ratios_against_the_first_variant():
    from app.bench import variant_table
    rows = [dict(dx=0.01, n_fluid=1000, variant="jacobi/stored", ms_per_step=20.0,
                 cg_iterations=60.0, phase_ms={"cg": 12.0}),
            dict(dx=0.01, n_fluid=1000, variant="multigrid/stored", ms_per_step=14.0,
                 cg_iterations=6.0, phase_ms={"cg": 6.0})]
    last = variant_table(rows, ["jacobi/stored", "multigrid/stored"]).splitlines()[-1].split()
    # iterations 6 / 60 = 0.1, CG time 6 / 12 = 0.5
    assert last[1] == "multigrid/stored" and [float(v) for v in last[-2:]] == [0.1, 0.5]


def test_bench_case_on_a_scene_with_the_multigrid(ti_debug):
    # --scene: the scene at its own settings but dx; the variant is recorded with the row
    from app.bench import bench_case
    from scenes import get_scene
    sc = get_scene("hydrostatic")
    n_fluid = sc.create_particles(sc.resolve({"dx": 0.05})).count(0)
    r = bench_case(0.05, steps=2, warmup=1, scene="hydrostatic", preconditioner="multigrid")
    assert r["n_fluid"] == n_fluid and r["variant"] == "multigrid/stored"
    assert 0 < r["cg_iterations"] <= 30

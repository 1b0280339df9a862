"""GMM fitting and GMR speed: our R^3 x S^3 model against the ``gmr`` library and a plain loop.

    .venv/bin/pip install gmr           # benchmark-only: not a project dependency
    python bench/gmm.py --rounds 3 --seconds 0.5

Data: the shipped demonstrations of each of the 7 skills (``recordings/demos/<slug>/``),
turned into training pairs once by ``skillgraph.sacngmm.fitting.training_data`` (goal-centred
current position -> next position, next orientation). Reading the bags is not timed.

Peers (all in this interpreter, on the same arrays):

* ``gmr`` (pip ``gmr``, Euclidean GMM/GMR): ``GMM(n_components=K, random_state=0)
  .from_samples(X)`` on the 10-D data ``[e, q]`` with the quaternion as 4 plain numbers
  (its defaults: random init, ``R_diff=1e-4``, ``n_iter=100``); GMR by
  ``predict([0, 1, 2], X)`` (batched) and, per single query, both ``predict`` on a
  (1, 3) array and ``condition([0, 1, 2], x)`` followed by the conditional mixture's
  mean (``priors @ means``). The faster of the two single-query paths is the peer.
  gmr returns the 4 quaternion numbers as a plain weighted average (not unit, no
  Frechet mean), so it does less work per query than ours.
* a plain per-sample Python loop implementation of our GMR (``LoopGMR`` below): for
  each query, for each component, responsibilities and conditional means with numpy
  on small arrays, then the Frechet-mean loop. It is checked against
  ``GMRModel.predict`` to 1e-9 on every skill before anything is timed.

What is measured, ``--rounds`` rounds interleaved (peer first on odd rounds), medians:

1. EM fit time per skill: ``fit_gmm(e, q, K, times=..., init="time")`` (the skill
   fitter's settings) vs gmr's ``from_samples``; also seconds per EM iteration, since
   the two stop on different criteria.
2. GMR queries/s on ``--gmr-skill``'s model (N=1000 query inputs = training inputs
   resampled with 1 cm noise, seeded): ours batched (one ``predict`` on (N, 3)), ours
   single (``predict`` on (3,) in a Python loop: the executor's control step), gmr
   batched and single, the plain loop (single).
3. Batch GMR for many starts: ours and gmr's batched ``predict`` for N = 1 ... 10000.

BLAS runs single-threaded (``OPENBLAS_NUM_THREADS`` etc. default to 1; set them to
override): see the note at the imports.

Goals (issue 3): our single-query GMR >= gmr's single query; our batched per-query
rate > gmr's batched; EM under 1 s per skill (median, every skill). Results go to
``bench/gmm.json``.
"""

from __future__ import annotations

import json
import math
import os
import statistics
import sys
import time
from importlib import metadata
from pathlib import Path

# One BLAS thread unless the caller says otherwise (set before numpy loads): the arrays
# here are small, and on a loaded machine a multi-threaded BLAS call that waits for a busy
# core stalls for milliseconds, which hit gmr's calls (scipy/BLAS-heavy) far more than
# ours and made its timings swing by 10-100x between runs. Both sides share the setting.
BLAS_ENV = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")
for _var in BLAS_ENV:
    os.environ.setdefault(_var, "1")

import benchlib  # noqa: E402 - bench/benchlib.py, first: it puts this checkout on sys.path
import numpy as np  # noqa: E402

from skillgraph.bags.demo import read_demo  # noqa: E402
from skillgraph.sacngmm.fitting import DEFAULT_REG, find_demo_bags, training_data  # noqa: E402
from skillgraph.skill_ids import SKILLS, skill_info  # noqa: E402
from skillgraph.skills.gmm import LOG_2PI, ManifoldGMM, fit_gmm  # noqa: E402
from skillgraph.skills.gmr import FRECHET_ITERATIONS, GMRModel  # noqa: E402

N_IN = 3
IN_IDX = [0, 1, 2]
BATCH_SIZES = (1, 10, 100, 1000, 10000)
N_QUERIES = 1000
QUERY_NOISE_M = 0.01
MATCH_TOL = 1e-9


# --------------------------------------------------------------------------- plain loop peer

def _qmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return np.array([aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw,
                     aw * bw - ax * bx - ay * by - az * bz])


def _qconj(q: np.ndarray) -> np.ndarray:
    return np.array([-q[0], -q[1], -q[2], q[3]])


def _qexp(base: np.ndarray, v: np.ndarray) -> np.ndarray:
    n = math.sqrt(float(v @ v))
    sinc = math.sin(n) / n if n > 1e-12 else 1.0 - n * n / 6.0
    return _qmul(base, np.array([v[0] * sinc, v[1] * sinc, v[2] * sinc, math.cos(n)]))


def _qlog(base: np.ndarray, q: np.ndarray) -> np.ndarray:
    r = _qmul(_qconj(base), q)
    if r[3] < 0.0:
        r = -r
    s = math.sqrt(float(r[:3] @ r[:3]))
    if s <= 1e-12:
        return r[:3].copy()
    return r[:3] * (math.atan2(s, min(max(r[3], -1.0), 1.0)) / s)


class LoopGMR:
    """Our GMR, one query and one component at a time (the "plain Python loop" peer).

    Built straight from the mixture (not from GMRModel) so the check against the
    vectorised code is an independent one: Sigma_ii^-1, the gain Sigma_oi Sigma_ii^-1
    and log|Sigma_ii| per component, once.
    """

    def __init__(self, gmm: ManifoldGMM, n_in: int = N_IN):
        self.n_in = n_in
        self.k = gmm.n_components
        self.d_out = gmm.dim_e - n_in
        self.comps = []
        for j in range(self.k):
            s = gmm.covs[j]
            s_ii_inv = np.linalg.inv(s[:n_in, :n_in])
            self.comps.append((
                gmm.means_e[j, :n_in].copy(), gmm.means_e[j, n_in:].copy(), gmm.means_q[j].copy(),
                math.log(gmm.priors[j]), s_ii_inv, s[n_in:, :n_in] @ s_ii_inv,
                float(np.linalg.slogdet(s[:n_in, :n_in])[1]),
            ))

    def predict_one(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        d = self.d_out
        logp, out_e_k, q_k = [], [], []
        for mu_in, mu_oe, mu_q, log_prior, s_inv, gain, log_det in self.comps:
            diff = x - mu_in
            logp.append(log_prior - 0.5 * (float(diff @ s_inv @ diff) + log_det + self.n_in * LOG_2PI))
            m = gain @ diff
            out_e_k.append(mu_oe + m[:d])
            q_k.append(_qexp(mu_q, m[d:]))
        top = max(logp)
        h = np.array([math.exp(lp - top) for lp in logp])
        h /= h.sum()
        out_e = np.zeros(d)
        for j in range(self.k):
            out_e += h[j] * out_e_k[j]
        mu = q_k[int(np.argmax(h))]
        for _ in range(FRECHET_ITERATIONS):
            step = np.zeros(3)
            for j in range(self.k):
                step += h[j] * _qlog(mu, q_k[j])
            mu = _qexp(mu, step)
        return out_e, mu / math.sqrt(float(mu @ mu)), h


# --------------------------------------------------------------------------- helpers

def _rate(fn, seconds: float, min_calls: int = 3) -> float:
    """Calls of ``fn`` per second over at least ``seconds`` and ``min_calls`` calls."""
    return benchlib.rate(fn, seconds, min_calls=min_calls)


def _single_loop_rate(predict_one, queries: np.ndarray, seconds: float) -> float:
    """Queries/s of one-query-at-a-time calls cycling through ``queries``."""
    i = [0]
    n = len(queries)

    def step():
        predict_one(queries[i[0] % n])
        i[0] += 1

    return _rate(step, seconds, min_calls=50)


def _gmr_fit(x10: np.ndarray, k: int, seed: int):
    from gmr import GMM
    return GMM(n_components=k, random_state=seed).from_samples(x10)


def _gmr_iterations(x10: np.ndarray, k: int, seed: int) -> int:
    """EM iterations gmr's from_samples runs (E-steps counted; untimed run)."""
    from gmr import GMM
    g = GMM(n_components=k, random_state=seed)
    calls = [0]
    orig = g.to_responsibilities

    def counted(x):
        calls[0] += 1
        return orig(x)

    g.to_responsibilities = counted
    g.from_samples(x10)
    return calls[0]


def _gmr_condition_mean(g, x: np.ndarray) -> np.ndarray:
    c = g.condition(IN_IDX, x)
    return c.priors @ c.means


def _queries(inputs: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    return inputs[rng.integers(len(inputs), size=n)] + rng.normal(0.0, QUERY_NOISE_M, size=(n, inputs.shape[1]))


def _max_abs(a, b) -> float:
    return float(np.max(np.abs(np.asarray(a) - np.asarray(b))))


# --------------------------------------------------------------------------- main

def main(argv: list[str] | None = None) -> int:
    ap = benchlib.parser(__doc__, __file__)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--seconds", type=float, default=0.5, help="seconds per GMR rate measurement per round")
    ap.add_argument("--components", type=int, default=4)
    ap.add_argument("--seed", type=int, default=0, help="gmr's random_state and the query generator's seed")
    ap.add_argument("--demos", type=Path, default=benchlib.REPO / "recordings" / "demos")
    ap.add_argument("--skills", default=",".join(s.slug for s in SKILLS), help="comma-separated skill slugs")
    ap.add_argument("--gmr-skill", default="A", help="skill whose model the GMR rates use")
    args = ap.parse_args(argv)
    load_watch = benchlib.start()  # the machine's load before, during and after (bench/machine_load.py)
    try:
        import gmr  # noqa: F401
    except ImportError:
        print("bench/gmm.py: the peer library `gmr` is not installed (benchmark-only, not a project "
              "dependency): pip install gmr   (e.g. .venv/bin/pip install gmr)", file=sys.stderr)
        return 2
    t_start = time.perf_counter()
    k = args.components
    slugs = [skill_info(s).slug for s in args.skills.split(",") if s.strip()]
    gmr_slug = skill_info(args.gmr_skill).slug
    if gmr_slug not in slugs:
        slugs.append(gmr_slug)

    # Data, once (untimed).
    data = {}
    for slug in slugs:
        demos = [read_demo(b) for b in find_demo_bags(args.demos / slug)]
        data[slug] = training_data(demos)
    print("data: " + ", ".join(f"{s} {len(d.e)} samples/{d.n_demos} demos" for s, d in data.items()), flush=True)

    def ours_fit(slug):
        d = data[slug]
        return fit_gmm(d.e, d.q, k, times=d.times, init="time", seed=0, reg=DEFAULT_REG)

    def x10(slug):
        return np.hstack([data[slug].e, data[slug].q])

    # Warm-up fits (untimed): the models for GMR, iteration counts and a sanity check that
    # both fits are usable (mean next-position error of GMR on the training inputs).
    fits, peer_fits, fit_info = {}, {}, {}
    for slug in slugs:
        d = data[slug]
        fits[slug] = ours_fit(slug)
        peer_fits[slug] = _gmr_fit(x10(slug), k, args.seed)
        out_e, _, _ = GMRModel.from_gmm(fits[slug].gmm, N_IN).predict(d.e[:, :N_IN])
        peer_out = peer_fits[slug].predict(IN_IDX, d.e[:, :N_IN])
        fit_info[slug] = {
            "n_samples": int(len(d.e)), "n_demos": d.n_demos,
            "ours_iterations": fits[slug].iterations, "ours_converged": fits[slug].converged,
            "gmr_iterations": _gmr_iterations(x10(slug), k, args.seed),
            "ours_train_next_pos_error_mm": float(np.mean(np.linalg.norm(out_e - d.e[:, N_IN:], axis=1)) * 1e3),
            "gmr_train_next_pos_error_mm": float(
                np.mean(np.linalg.norm(peer_out[:, :3] - d.e[:, N_IN:], axis=1)) * 1e3),
        }
        fit_info[slug]["gmr_hit_iteration_cap"] = fit_info[slug]["gmr_iterations"] >= 100  # its n_iter default

    # Validate the plain-loop peer against the vectorised GMR on every skill, and gmr's
    # single-query paths against its batched predict.
    rng = np.random.default_rng(args.seed)
    worst = 0.0
    for slug in slugs:
        model = GMRModel.from_gmm(fits[slug].gmm, N_IN)
        loop = LoopGMR(fits[slug].gmm, N_IN)
        xs = _queries(data[slug].e[:, :N_IN], N_QUERIES, rng)
        out_e, q, h = model.predict(xs)
        for i, x in enumerate(xs):
            le, lq, lh = loop.predict_one(x)
            err = max(_max_abs(le, out_e[i]), _max_abs(lq, q[i]), _max_abs(lh, h[i]))
            worst = max(worst, err)
            assert err < MATCH_TOL, f"plain loop != vectorised GMR for {slug} query {i}: {err:.3g}"
        se, sq, sh = model.predict(xs[0])
        assert max(_max_abs(se, out_e[0]), _max_abs(sq, q[0]), _max_abs(sh, h[0])) < MATCH_TOL
        g = peer_fits[slug]
        gb = g.predict(IN_IDX, xs[:50])
        for i in range(50):
            assert _max_abs(g.predict(IN_IDX, xs[i:i + 1])[0], gb[i]) < MATCH_TOL
            assert _max_abs(_gmr_condition_mean(g, xs[i]), gb[i]) < MATCH_TOL
    print(f"validated: plain loop == vectorised GMR on {len(slugs)} skills x {N_QUERIES} queries "
          f"(max abs diff {worst:.2e}); gmr single-query paths == gmr batched", flush=True)

    # GMR inputs for the rate measurements: one query set per batch size.
    model = GMRModel.from_gmm(fits[gmr_slug].gmm, N_IN)
    loop = LoopGMR(fits[gmr_slug].gmm, N_IN)
    peer = peer_fits[gmr_slug]
    qrng = np.random.default_rng(args.seed + 1)
    inputs = data[gmr_slug].e[:, :N_IN]
    batches = {n: _queries(inputs, n, qrng) for n in BATCH_SIZES}
    singles = batches[N_QUERIES]

    gmr_sets = {
        "ours_single": lambda s: _single_loop_rate(model.predict, singles, s),
        "gmr_single_predict": lambda s: _single_loop_rate(lambda x: peer.predict(IN_IDX, x[None]), singles, s),
        "gmr_single_condition": lambda s: _single_loop_rate(lambda x: _gmr_condition_mean(peer, x), singles, s),
        "loop_single": lambda s: _single_loop_rate(loop.predict_one, singles, s),
    }
    for n in BATCH_SIZES:
        xb = batches[n]
        gmr_sets[f"ours_batch_{n}"] = lambda s, xb=xb, n=n: n * _rate(lambda: model.predict(xb), s)
        gmr_sets[f"gmr_batch_{n}"] = lambda s, xb=xb, n=n: n * _rate(lambda: peer.predict(IN_IDX, xb), s)
    pairs = [("ours_single", "gmr_single_predict"), ("loop_single", "gmr_single_condition")] + \
            [(f"ours_batch_{n}", f"gmr_batch_{n}") for n in BATCH_SIZES]

    rounds = []
    for r in range(args.rounds):  # peer first on odd rounds
        fit_s = {}
        for slug in slugs:
            t = {}
            for who in benchlib.in_turn(r, ("ours", "gmr")):
                t0 = time.perf_counter()
                if who == "ours":
                    ours_fit(slug)
                else:
                    _gmr_fit(x10(slug), k, args.seed)
                t[who] = time.perf_counter() - t0
            fit_s[slug] = t
        qps = {}
        for a, b in pairs:
            for name in benchlib.in_turn(r, (a, b)):
                qps[name] = gmr_sets[name](args.seconds)
        rounds.append({"fit_seconds": fit_s, "queries_per_s": qps})
        worst_fit = max(t["ours"] for t in fit_s.values())
        print(f"round {r + 1}/{args.rounds}: EM max {worst_fit:.3f} s/skill (gmr max "
              f"{max(t['gmr'] for t in fit_s.values()):.3f}) | GMR single ours {qps['ours_single']:.0f}/s, "
              f"gmr {max(qps['gmr_single_predict'], qps['gmr_single_condition']):.0f}/s, "
              f"loop {qps['loop_single']:.0f}/s | batch 1000 ours {qps['ours_batch_1000']:.0f}/s, "
              f"gmr {qps['gmr_batch_1000']:.0f}/s", flush=True)

    def med(f):
        return benchlib.median_over(rounds, f)

    fit_med = {slug: {"ours_s": med(lambda r, s=slug: r["fit_seconds"][s]["ours"]),
                      "gmr_s": med(lambda r, s=slug: r["fit_seconds"][s]["gmr"]),
                      "gmr_over_ours": med(lambda r, s=slug: r["fit_seconds"][s]["gmr"] / r["fit_seconds"][s]["ours"])}
               for slug in slugs}
    for slug, m in fit_med.items():
        m["ours_ms_per_iteration"] = 1e3 * m["ours_s"] / fit_info[slug]["ours_iterations"]
        m["gmr_ms_per_iteration"] = 1e3 * m["gmr_s"] / fit_info[slug]["gmr_iterations"]
    qps_med = {name: med(lambda r, n=name: r["queries_per_s"][n]) for name in gmr_sets}

    def gmr_single(r):
        return max(r["queries_per_s"]["gmr_single_predict"], r["queries_per_s"]["gmr_single_condition"])

    qps_med["gmr_single_best"] = med(gmr_single)
    ratios = {
        "single_ours_over_gmr_single": med(lambda r: r["queries_per_s"]["ours_single"] / gmr_single(r)),
        "single_ours_over_loop_single": med(
            lambda r: r["queries_per_s"]["ours_single"] / r["queries_per_s"]["loop_single"]),
        "batch1000_ours_over_gmr_batch1000": med(
            lambda r: r["queries_per_s"]["ours_batch_1000"] / r["queries_per_s"]["gmr_batch_1000"]),
        "batch1000_ours_over_loop_single": med(
            lambda r: r["queries_per_s"]["ours_batch_1000"] / r["queries_per_s"]["loop_single"]),
        "batch1000_ours_over_ours_single": med(
            lambda r: r["queries_per_s"]["ours_batch_1000"] / r["queries_per_s"]["ours_single"]),
        "batch_ours_over_gmr_by_n": {str(n): med(
            lambda r, n=n: r["queries_per_s"][f"ours_batch_{n}"] / r["queries_per_s"][f"gmr_batch_{n}"])
            for n in BATCH_SIZES},
        "em_gmr_over_ours_by_skill": {s: m["gmr_over_ours"] for s, m in fit_med.items()},
        "em_gmr_over_ours_median_over_skills": statistics.median(m["gmr_over_ours"] for m in fit_med.values()),
        "em_per_iteration_gmr_over_ours_median_over_skills": statistics.median(
            m["gmr_ms_per_iteration"] / m["ours_ms_per_iteration"] for m in fit_med.values()),
    }
    goals = {
        "single_query_at_least_gmr_single": ratios["single_ours_over_gmr_single"] >= 1.0,
        "batch_per_query_faster_than_gmr_batch": ratios["batch1000_ours_over_gmr_batch1000"] > 1.0,
        "em_under_1s_every_skill": all(m["ours_s"] < 1.0 for m in fit_med.values()),
    }
    result = benchlib.header(__file__, {p: metadata.version(p) for p in ("gmr", "scipy")}) | {
        "params": {"rounds": args.rounds, "seconds": args.seconds, "components": k, "seed": args.seed,
                   "ours_fit": {"init": "time", "reg": DEFAULT_REG, "max_iter": 200, "tol": 1e-7},
                   "gmr_fit": {"init_params": "random", "R_diff": 1e-4, "n_iter": 100, "data": "10-D [e, q]"},
                   "blas_threads_env": {v: os.environ.get(v) for v in BLAS_ENV},
                   "gmr_skill": gmr_slug, "n_queries": N_QUERIES, "query_noise_m": QUERY_NOISE_M,
                   "batch_sizes": list(BATCH_SIZES), "frechet_iterations": FRECHET_ITERATIONS,
                   "loop_match_tol": MATCH_TOL, "loop_match_max_abs_diff": worst},
        "fit_info": fit_info,
        "median": {"fit": fit_med, "queries_per_s": qps_med},
        "ratios": ratios,
        "goals_met": goals,
        "rounds": rounds,
        "total_seconds": time.perf_counter() - t_start,
    }
    benchlib.save(result, args.out, load_watch)

    print(f"\nEM fit (K={k}), median of {args.rounds} rounds")
    print(f"{'skill':<8} {'N':>5} {'ours s':>8} {'iters':>5} {'ms/it':>6} {'gmr s':>8} {'iters':>5} {'ms/it':>6} "
          f"{'gmr/ours':>8} {'err mm ours/gmr':>16}")
    for slug, m in fit_med.items():
        fi = fit_info[slug]
        print(f"{slug:<8} {fi['n_samples']:>5} {m['ours_s']:>8.3f} {fi['ours_iterations']:>5} "
              f"{m['ours_ms_per_iteration']:>6.2f} {m['gmr_s']:>8.3f} {fi['gmr_iterations']:>5} "
              f"{m['gmr_ms_per_iteration']:>6.2f} {m['gmr_over_ours']:>8.2f} "
              f"{fi['ours_train_next_pos_error_mm']:>7.2f}/{fi['gmr_train_next_pos_error_mm']:<7.2f}")
    print(f"\nGMR queries/s on skill {gmr_slug} (median)")
    for name in ("ours_single", "gmr_single_predict", "gmr_single_condition", "loop_single"):
        print(f"  {name:<22} {qps_med[name]:>12.0f}   ({1e6 / qps_med[name]:.1f} us/query)")
    print(f"  {'N':>6} {'ours batch q/s':>16} {'gmr batch q/s':>16} {'ours/gmr':>9}")
    for n in BATCH_SIZES:
        print(f"  {n:>6} {qps_med[f'ours_batch_{n}']:>16.0f} {qps_med[f'gmr_batch_{n}']:>16.0f} "
              f"{ratios['batch_ours_over_gmr_by_n'][str(n)]:>9.2f}")
    print("\nratios: " + json.dumps({k_: v for k_, v in ratios.items() if not isinstance(v, dict)}, indent=2))
    print("goals_met: " + json.dumps(result["goals_met"], indent=2))
    print(f"({result['total_seconds']:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""How well a perfect depth profile predicts a DAgger run's expert labels (the look-ahead expert).

    cargo run --release --example depth -- 64 RUN/iter-*/train-*   # writes depth.f32 per session
    python depth_r2.py RUN

Per frame, 64 ray-cast depths across the field of view (what an ideal vision system could
recover), optionally with the heading; scikit-learn-style RBF kernel ridge trained on iterations
0-4, R^2 of the expert's command on iteration 5 (BENCHMARKS.md, "What limited the look-ahead
expert"). Run against a look-ahead-expert run (`{"expert": {"visible": null}}`).
"""
import sys
import numpy as np, csv, glob, os, math
from sklearn.metrics.pairwise import rbf_kernel
from scipy.linalg import solve
rows = []
for d in sorted(glob.glob(sys.argv[1].rstrip('/') + '/iter-*/train-*')):
    D = np.fromfile(f'{d}/depth.f32', dtype='<f4').reshape(-1, 64)
    flown = [r for r in csv.DictReader(open(f'{d}/flown.csv'))]
    labels = {int(r['frame']): float(r['yaw']) for r in csv.DictReader(open(f'{d}/labels.csv'))}
    it = int(d.split('iter-')[1].split('/')[0])
    for i, r in enumerate(flown):
        f = int(r['frame'])
        if f in labels:
            rows.append((it, D[i], labels[f], float(r['heading_rad'])))
it = np.array([r[0] for r in rows]); X = np.stack([r[1] for r in rows]).astype(np.float64); y = np.array([r[2] for r in rows]); h = np.array([r[3] for r in rows])
wrap = lambda a: (a + math.pi) % (2*math.pi) - math.pi
hold = 2.0 * wrap(-h); res = y - hold
tr, te = np.where(it < 5)[0], np.where(it == 5)[0]
rng = np.random.default_rng(0)
idx = rng.choice(tr, size=6000, replace=False)
def r2(a, b): return 1 - ((a-b)**2).mean()/((b-b.mean())**2).mean()
crit = np.abs(res[te]) > 0.3
def report(name, pu):
    pu = np.clip(pu, -1, 1); e = np.abs(pu - y[te])
    print('%-40s R2(u) %.3f  mae %.3f  mae crit %.3f  mae open %.3f' % (name, r2(pu, y[te]), e.mean(), e[crit].mean(), e[~crit].mean()))
def krr(F, t, gs, lam=0.01):
    mu, sd = F[idx].mean(0), F[idx].std(0) + 1e-9
    Z = (F - mu)/sd
    sub = Z[idx][rng.choice(len(idx), 2000)]
    g0 = 1/np.median(((sub[:1000] - sub[1000:])**2).sum(1))
    K = rbf_kernel(Z[idx], Z[idx], gamma=gs*g0); Kt = rbf_kernel(Z[te], Z[idx], gamma=gs*g0)
    m = t[idx].mean()
    a = solve(K + lam*np.eye(len(K)), t[idx]-m, assume_a='pos')
    return Kt @ a + m
inv = 1/np.maximum(X, 0.3)
for gs in [0.25, 1, 4]:
    report('1/depth gs=%g -> residual+hold' % gs, krr(inv, res, gs) + hold[te])
    report('1/depth gs=%g -> u' % gs, krr(inv, y, gs))
    F = np.hstack([inv, np.repeat(h[:, None], 16, axis=1)])
    report('1/depth+h gs=%g -> u' % gs, krr(F, y, gs))

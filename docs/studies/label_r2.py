"""How well the image features predict a DAgger run's labels, with and without the heading.

    for d in RUN/iter-*/train-*; do sudav features $d -o FEAT/$(echo $d | tr / _).npy; done
    python label_r2.py RUN FEAT

Trains scikit-learn's RBF KernelRidge (median-heuristic gamma times a scale, standardised
features) on frames of iterations 0-4 and scores R^2 on iteration 5's frames (BENCHMARKS.md).
"""
import numpy as np, csv, glob, os, math, sys
RUN, FEAT = sys.argv[1].rstrip('/'), sys.argv[2]
from sklearn.kernel_ridge import KernelRidge
rows = []
for d in sorted(glob.glob(f'{RUN}/iter-*/train-*')):
    n = d.replace('/', '_')
    X = np.load(f'{FEAT}/{n}.npy')
    flown = {int(r['frame']): r for r in csv.DictReader(open(f'{d}/flown.csv'))}
    labels = {}
    for r in csv.DictReader(open(f'{d}/labels.csv')):
        labels[int(r['frame'])] = float(r['yaw'])
    frames = sorted(int(os.path.basename(p)[:-4]) for p in glob.glob(f'{d}/frames/*.png'))
    assert len(frames) == X.shape[0], (d, len(frames), X.shape)
    it = int(d.split('iter-')[1].split('/')[0])
    for i, f in enumerate(frames):
        if f in labels:
            h = float(flown[f]['heading_rad'])
            rows.append((it, X[i], labels[f], h))
it = np.array([r[0] for r in rows]); X = np.stack([r[1] for r in rows]); y = np.array([r[2] for r in rows]); h = np.array([r[3] for r in rows])
wrap = lambda a: (a + math.pi) % (2*math.pi) - math.pi
res = y - 2.0 * wrap(-h)
print('frames', len(y), 'per iter', np.bincount(it))
mu, sd = X.mean(0), X.std(0); sd[sd < 1e-12] = 1
Z = (X - mu) / sd
tr, te = it < 5, it == 5
rng = np.random.default_rng(0)
idx = rng.choice(np.where(tr)[0], size=min(6000, tr.sum()), replace=False)
sub = Z[idx][rng.choice(len(idx), 2000)]
d2 = ((sub[:1000] - sub[1000:])**2).sum(1)
g0 = 1/np.median(d2)
def r2(a, b): return 1 - ((a-b)**2).mean()/((b-b.mean())**2).mean()
def fit(F, t, gs=0.25, lam=0.01):
    m = KernelRidge(kernel='rbf', gamma=g0*gs, alpha=lam)
    mt = t[idx].mean()
    m.fit(F[idx], t[idx]-mt)
    p = m.predict(F[te]) + mt
    return r2(np.clip(p, -5, 5), t[te]), p
print('A image -> residual (as now): R2 %.3f' % fit(Z, res)[0])
print('A2 image -> raw label: R2 %.3f' % fit(Z, y)[0])
for reps in [50, 200, 800]:
    hs = (h - h[idx].mean()) / h[idx].std()
    H = np.repeat(hs[:, None], reps, axis=1)
    F = np.hstack([Z, H])
    print('B image+heading x%d -> residual: R2 %.3f' % (reps, fit(F, res)[0]), ' -> raw label: R2 %.3f' % fit(F, y)[0])
print('grid (image -> residual):')
for gs in [0.1, 0.25, 0.5, 1.0]:
    for lam in [0.001, 0.01, 0.1]:
        print(' gamma x%.2f lambda %g: R2 %.3f' % (gs, lam, fit(Z, res, gs, lam)[0]))
idx = rng.choice(np.where(tr)[0], size=min(12000, tr.sum()), replace=False)
print('12000 train frames, x0.25, 0.01: R2 %.3f' % fit(Z, res)[0])
# how big are the errors where it matters: frames with |residual| > 0.3
r2v, p = fit(Z, res)
big = np.abs(res[te]) > 0.3
print('frames with |residual|>0.3: %.1f%%, mean abs error there %.3f, elsewhere %.3f' % (100*big.mean(), np.abs(p-res[te])[big].mean(), np.abs(p-res[te])[~big].mean()))

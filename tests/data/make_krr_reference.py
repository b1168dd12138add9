"""Reference predictions of scikit-learn's KernelRidge(kernel="rbf") for tests/model_sklearn.rs.

    python3 -m venv /tmp/skl && /tmp/skl/bin/pip install numpy scikit-learn
    /tmp/skl/bin/python tests/data/make_krr_reference.py

Writes, per case NAME, tests/data/krr_NAME_{x_train,y,x_test,pred}.npy plus
krr_NAME_params.json (gamma, alpha). Features are float32 (what sudav stores); scikit-learn
fits on the same values widened to float64. Labels and predictions are float64.
"""
import json
import os

import numpy as np
import sklearn
from sklearn.kernel_ridge import KernelRidge

HERE = os.path.dirname(os.path.abspath(__file__))


def case(name, n, d, n_test, gamma, alpha, seed):
    rng = np.random.default_rng(seed)
    rank = 8
    load = rng.standard_normal((rank, d)) / np.sqrt(rank)
    z = rng.standard_normal((n + n_test, rank))
    x = (z @ load + 0.3 * rng.standard_normal((n + n_test, d))).astype(np.float32)
    y = np.tanh(z[:, 0] + 0.5 * np.sin(z[:, 1]) * z[:, 2])
    x_train, x_test = x[:n], x[n:]
    y_train = y[:n].astype(np.float64)
    model = KernelRidge(kernel="rbf", gamma=gamma, alpha=alpha)
    model.fit(x_train.astype(np.float64), y_train)
    pred = model.predict(x_test.astype(np.float64))
    np.save(os.path.join(HERE, f"krr_{name}_x_train.npy"), x_train)
    np.save(os.path.join(HERE, f"krr_{name}_y.npy"), y_train)
    np.save(os.path.join(HERE, f"krr_{name}_x_test.npy"), x_test)
    np.save(os.path.join(HERE, f"krr_{name}_pred.npy"), pred.astype(np.float64))
    with open(os.path.join(HERE, f"krr_{name}_params.json"), "w") as f:
        json.dump({"gamma": gamma, "alpha": alpha, "n": n, "d": d, "n_test": n_test,
                   "sklearn": sklearn.__version__, "numpy": np.__version__}, f, indent=1)
        f.write("\n")
    print(name, "pred range", pred.min(), pred.max())


if __name__ == "__main__":
    case("small", n=200, d=50, n_test=50, gamma=0.02, alpha=0.1, seed=1)
    case("wide", n=300, d=600, n_test=60, gamma=1.0 / 1200, alpha=0.05, seed=2)

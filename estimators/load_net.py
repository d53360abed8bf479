"""The load network: normal load from the contact-patch length parameter and the speed.

The paper's network (Khaleghian et al. 2016, Fig. 9): a two-layer feed-forward net,
10 sigmoid hidden neurons and one linear output, inputs the length parameter of
eq. (1) and the speed (the inflation pressure optionally as a third input),

    Fz = y_s·(W₂·σ(W₁·(x − x_m)/x_s + b₁) + b₂) + y_m .

Training (:func:`train_load_network`) uses torch, imported lazily, with the
Levenberg–Marquardt algorithm that MATLAB's toolbox (the paper's) uses by default,
normalised inputs and output, a fixed seed and early stopping on a held-out part of
the data. Inference (:class:`LoadNetwork`) is numpy only and equals the torch forward
pass to rounding. The weights travel in a small ``.npz`` with metadata — tire name and
fingerprint, sample rate, input ranges, format version, training figures — and loading
them for another tire or sample rate is a ValueError: each tire size needs its own
network, as the paper says, and the length parameter depends on the sample rate.

This module never imports ``tire_env``.
"""

from __future__ import annotations

import io
import json
import math
import zipfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

FORMAT_VERSION = 1
"""Version of the ``.npz`` layout; files of another version are refused."""

INPUTS = ("length", "speed", "pressure")
"""Input names, in order; a two-input network uses the first two."""

DATA_DIR = Path(__file__).resolve().parent / "data"
"""Where the shipped weights live."""

_ARRAYS = ("w1", "b1", "w2", "b2", "x_mean", "x_scale", "y_mean", "y_scale", "input_low",
           "input_high")


SHIPPED_RATES = (250.0, 500.0, 1000.0, 5000.0)
"""Sample rates of the shipped family [Hz]: a rate in 250 Hz–20 kHz uses the member
nearest to it in log-rate (:func:`family_rate`). The length parameter's bias depends on
the rate below ~1 kHz (few samples per patch crossing: 3.6 at 250 Hz and 50 km/h), little
above it; the error of each rate with its member is in docs/intelligent-tire.md."""


def family_rate(sample_rate_hz: float, rates: tuple[float, ...] = SHIPPED_RATES) -> float:
    """The member of a family of rates nearest to ``sample_rate_hz`` in log-rate."""
    fs = float(sample_rate_hz)
    if not (math.isfinite(fs) and fs > 0.0):
        raise ValueError(f"sample_rate_hz={sample_rate_hz!r} must be a positive number")
    return min(rates, key=lambda r: (abs(math.log(fs / r)), r))


def shipped_path(tire_name: str, sample_rate_hz: float) -> Path:
    """Path of the shipped weights for a tire (preset name) and sample rate."""
    return DATA_DIR / f"load_net_{tire_name}_{round(float(sample_rate_hz))}hz.npz"


def cache_dir() -> Path:
    """The per-user directory of retrained networks: ``$TIRE_ENV_CACHE``, else
    ``$XDG_CACHE_HOME/tire-env``, else ``~/.cache/tire-env`` (never the package)."""
    import os

    env = os.environ.get("TIRE_ENV_CACHE")
    if env:
        return Path(env).expanduser()
    xdg = os.environ.get("XDG_CACHE_HOME")
    base = Path(xdg).expanduser() if xdg else Path.home() / ".cache"
    return base / "tire-env"


def fingerprint_key(tire_fingerprint: Mapping[str, float]) -> str:
    """A short stable name for a tire's constants (12 hex digits of their SHA-256)."""
    import hashlib

    text = json.dumps({k: float(v) for k, v in sorted(tire_fingerprint.items())},
                      sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:12]


def cached_path(tire_name: str, tire_fingerprint: Mapping[str, float],
                sample_rate_hz: float) -> Path:
    """Where ``tire-env retrain-load`` puts the network of a tire at a rate by default."""
    return (cache_dir() / "load_nets" / f"load_net_{tire_name}_"
            f"{fingerprint_key(tire_fingerprint)}_{round(float(sample_rate_hz))}hz.npz")


def find_cached(tire_name: str, tire_fingerprint: Mapping[str, float],
                sample_rate_hz: float) -> Path | None:
    """The cached network of this tire at this rate, or at the cached rate nearest to it
    in log-rate within the shipped family's spacing (×√2), or None."""
    exact = cached_path(tire_name, tire_fingerprint, sample_rate_hz)
    if exact.is_file():
        return exact
    folder = exact.parent
    if not folder.is_dir():
        return None
    stem = f"load_net_{tire_name}_{fingerprint_key(tire_fingerprint)}_"
    best: tuple[float, Path] | None = None
    for f in folder.glob(stem + "*hz.npz"):
        try:
            rate = float(f.name[len(stem):-len("hz.npz")])
        except ValueError:
            continue
        d = abs(math.log(float(sample_rate_hz) / rate)) if rate > 0 else math.inf
        if d <= 0.5 * math.log(2.0) + 1e-9 and (best is None or d < best[0]):
            best = (d, f)
    return None if best is None else best[1]


def _sigmoid(z: np.ndarray) -> np.ndarray:
    return 1.0 / (1.0 + np.exp(-z))


class LoadNetwork:
    """A trained load network (numpy inference).

    Args:
        w1: hidden weights, shape (H, n_inputs).
        b1: hidden biases (H,).
        w2: output weights (H,).
        b2: output bias (scalar).
        x_mean, x_scale: input normalisation (n_inputs,).
        y_mean, y_scale: output normalisation (scalars) [N].
        input_low, input_high: the trained input range (n_inputs,).
        metadata: tire, sample rate and the rest (see the module docstring).
        range_margin: a query within this fraction of the range outside it still
            counts as in range [-].
    """

    def __init__(self, w1: Any, b1: Any, w2: Any, b2: Any, x_mean: Any, x_scale: Any,
                 y_mean: Any, y_scale: Any, input_low: Any, input_high: Any, *,
                 metadata: Mapping[str, Any] | None = None, range_margin: float = 0.02) -> None:
        self.w1 = np.asarray(w1, dtype=float)
        if self.w1.ndim != 2 or not 2 <= self.w1.shape[1] <= 3:
            raise ValueError(f"w1 must have shape (hidden, 2 or 3), got {self.w1.shape}")
        h, k = self.w1.shape
        self.b1 = np.asarray(b1, dtype=float).reshape(h)
        self.w2 = np.asarray(w2, dtype=float).reshape(h)
        self.b2 = float(np.asarray(b2, dtype=float).reshape(()))
        self.x_mean = np.asarray(x_mean, dtype=float).reshape(k)
        self.x_scale = np.asarray(x_scale, dtype=float).reshape(k)
        self.y_mean = float(np.asarray(y_mean, dtype=float).reshape(()))
        self.y_scale = float(np.asarray(y_scale, dtype=float).reshape(()))
        self.input_low = np.asarray(input_low, dtype=float).reshape(k)
        self.input_high = np.asarray(input_high, dtype=float).reshape(k)
        for name in _ARRAYS:
            if not np.all(np.isfinite(getattr(self, name))):
                raise ValueError(f"load network {name} is not finite")
        if np.any(self.x_scale <= 0.0) or self.y_scale <= 0.0:
            raise ValueError("load network scales must be positive")
        if np.any(self.input_high < self.input_low):
            raise ValueError("load network input_high must be >= input_low")
        self.metadata: dict[str, Any] = dict(metadata or {})
        self.range_margin = float(range_margin)
        span = self.input_high - self.input_low
        self._lo = self.input_low - self.range_margin * span
        self._hi = self.input_high + self.range_margin * span
        # normalisation folded into the first layer: z = W1'·x + b1'
        self._w1x = self.w1 / self.x_scale
        self._b1x = self.b1 - self._w1x @ self.x_mean

    @property
    def n_inputs(self) -> int:
        """2 (length, speed) or 3 (length, speed, pressure)."""
        return self.w1.shape[1]

    @property
    def hidden(self) -> int:
        """Number of hidden (sigmoid) neurons."""
        return self.w1.shape[0]

    @property
    def tire_name(self) -> str:
        return str(self.metadata.get("tire_name", ""))

    @property
    def sample_rate_hz(self) -> float:
        return float(self.metadata.get("sample_rate_hz", 0.0))

    # --- inference -------------------------------------------------------------------

    def _inputs(self, length: Any, speed: Any, pressure: Any) -> np.ndarray:
        cols = [("length", length), ("speed", speed)]
        if self.n_inputs == 3:
            if pressure is None:
                raise ValueError("pressure is required: this network takes the inflation "
                                 "pressure as its third input")
            cols.append(("pressure", pressure))
        elif pressure is not None:
            raise ValueError("pressure was given but this network has no pressure input")
        arrs = []
        for name, value in cols:
            a = np.asarray(value, dtype=float)
            if not np.all(np.isfinite(a)):
                raise ValueError(f"{name} must be finite (an invalid revolution has no length: "
                                 f"leave it out)")
            arrs.append(a)
        return np.stack(np.broadcast_arrays(*arrs), axis=-1)

    def kernel_arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """This two-input network as the compiled estimator step's arrays
        (:func:`estimators.update_kernel.network_load`): ``weights`` (H, 4) — the input
        weights of length and speed with the normalisation folded in, the hidden biases,
        the output weights — and ``consts`` (7,) — the input range the queries are clipped
        to (length low, speed low, length high, speed high), the output bias, the output
        scale and mean."""
        if self.n_inputs != 2:
            raise ValueError(f"load_net takes {self.n_inputs} inputs (length, speed, "
                             "pressure); the pipeline feeds it (length, speed) only")
        weights = np.ascontiguousarray(np.column_stack(
            (self._w1x[:, 0], self._w1x[:, 1], self._b1x, self.w2)))
        consts = np.array([self._lo[0], self._lo[1], self._hi[0], self._hi[1], self.b2,
                           self.y_scale, self.y_mean])
        return weights, consts

    def predict(self, length: Any, speed: Any, pressure: Any = None
                ) -> tuple[np.ndarray, np.ndarray]:
        """Normal load [N] and whether each query is inside the trained input range.

        Args:
            length: contact-patch length parameter of eq. (1) [m].
            speed: speed [m/s].
            pressure: inflation pressure [Pa] (three-input networks only).

        Returns:
            (load, in_range), shaped like the broadcast inputs. A query outside the
            trained range is answered at the nearest point of the range (a bounded,
            finite value) and flagged False.

        Raises:
            ValueError: a non-finite input (named), or a missing/extra pressure.
        """
        x = self._inputs(length, speed, pressure)
        inside = np.all((x >= self._lo) & (x <= self._hi), axis=-1)
        xc = np.minimum(np.maximum(x, self._lo), self._hi)
        z = xc @ self._w1x.T + self._b1x
        y = _sigmoid(z) @ self.w2 + self.b2
        return y * self.y_scale + self.y_mean, inside

    def predict_one(self, length: float, speed: float, pressure: float | None = None
                    ) -> tuple[float, bool]:
        """:meth:`predict` for one query, as Python floats (the fast path per revolution)."""
        if self.n_inputs == 2 and pressure is None:
            if not (math.isfinite(length) and math.isfinite(speed)):
                raise ValueError(f"length={length!r} and speed={speed!r} must be finite")
            lo0, lo1 = self._lo[0], self._lo[1]
            hi0, hi1 = self._hi[0], self._hi[1]
            inside = lo0 <= length <= hi0 and lo1 <= speed <= hi1
            xl = min(max(length, lo0), hi0)
            xs = min(max(speed, lo1), hi1)
            z = self._w1x[:, 0] * xl + self._w1x[:, 1] * xs + self._b1x
            y = float(self.w2.dot(1.0 / (1.0 + np.exp(-z)))) + self.b2
            return y * self.y_scale + self.y_mean, bool(inside)
        load, ok = self.predict(length, speed, pressure)
        return float(load), bool(ok)

    # --- compatibility ---------------------------------------------------------------

    def check_compatible(self, tire_name: str | None = None, sample_rate_hz: float | None = None,
                         tire_fingerprint: Mapping[str, float] | None = None) -> None:
        """Raise ValueError if these weights were not trained for this tire and rate."""
        where = self.metadata.get("source", "these weights")
        if tire_name is not None and tire_name != self.tire_name:
            raise ValueError(
                f"{where} were trained for tire {self.tire_name!r}, not {tire_name!r}: each "
                f"tire needs its own network (tire-env retrain-load --vehicle {tire_name})")
        if sample_rate_hz is not None:
            fs = float(sample_rate_hz)
            if not math.isclose(fs, self.sample_rate_hz, rel_tol=1e-6):
                raise ValueError(
                    f"{where} were trained at sample_rate_hz={self.sample_rate_hz:g}, not "
                    f"{fs:g}: the length parameter depends on the sample rate (tire-env "
                    f"retrain-load --sample-rate {fs:g})")
        if tire_fingerprint is not None:
            stored = self.metadata.get("tire_fingerprint", {})
            diff = [k for k in sorted(set(stored) | set(tire_fingerprint))
                    if k not in stored or k not in tire_fingerprint
                    or not math.isclose(float(stored[k]), float(tire_fingerprint[k]),
                                        rel_tol=1e-9, abs_tol=1e-12)]
            if diff:
                detail = ", ".join(f"{k}: trained {stored.get(k)!r}, in use "
                                   f"{tire_fingerprint.get(k)!r}" for k in diff)
                raise ValueError(f"{where} do not match the tire in use ({detail}); retrain "
                                 f"with tire-env retrain-load")

    # --- files ---------------------------------------------------------------------------

    def arrays(self) -> dict[str, np.ndarray]:
        """The weight and normalisation arrays by name."""
        return {name: np.asarray(getattr(self, name), dtype=float) for name in _ARRAYS}

    def save(self, path: str | Path) -> Path:
        """Write the ``.npz`` (deterministic bytes: fixed zip timestamps, sorted JSON)."""
        p = Path(path)
        meta = dict(self.metadata)
        meta["format_version"] = FORMAT_VERSION
        meta["range_margin"] = self.range_margin
        meta.pop("source", None)
        entries = dict(self.arrays())
        entries["metadata"] = np.frombuffer(
            json.dumps(meta, sort_keys=True, separators=(",", ":")).encode("utf-8"),
            dtype=np.uint8)
        p.parent.mkdir(parents=True, exist_ok=True)
        buf = io.BytesIO()
        with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_DEFLATED) as zf:
            for name in sorted(entries):
                info = zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0))
                info.compress_type = zipfile.ZIP_DEFLATED
                info.external_attr = 0o644 << 16
                arr_buf = io.BytesIO()
                np.lib.format.write_array(arr_buf, np.ascontiguousarray(entries[name]),
                                          allow_pickle=False)
                zf.writestr(info, arr_buf.getvalue())
        p.write_bytes(buf.getvalue())
        return p

    @classmethod
    def load(cls, path: str | Path, *, tire_name: str | None = None,
             sample_rate_hz: float | None = None,
             tire_fingerprint: Mapping[str, float] | None = None) -> LoadNetwork:
        """Read a ``.npz`` written by :meth:`save` and check it against the tire in use.

        Raises:
            ValueError: missing, corrupt or truncated file, another format version, or
                weights for another tire / sample rate (the message says which).
        """
        p = Path(path)
        if not p.is_file():
            raise ValueError(f"load network file {str(p)!r} does not exist")
        try:
            with np.load(p, allow_pickle=False) as z:
                names = set(z.files)
                missing = [n for n in (*_ARRAYS, "metadata") if n not in names]
                if missing:
                    raise ValueError(f"missing entries {missing}")
                arrays = {n: np.array(z[n]) for n in _ARRAYS}
                meta = json.loads(bytes(np.asarray(z["metadata"], dtype=np.uint8)).decode())
        except (OSError, EOFError, KeyError, ValueError, zipfile.BadZipFile,
                json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise ValueError(f"load network file {str(p)!r} is corrupt or not a load-network "
                             f"file: {exc}") from None
        if not isinstance(meta, dict):
            raise ValueError(f"load network file {str(p)!r} has no metadata dictionary")
        if meta.get("format_version") != FORMAT_VERSION:
            raise ValueError(f"load network file {str(p)!r} has format version "
                             f"{meta.get('format_version')!r}; this code reads version "
                             f"{FORMAT_VERSION}")
        margin = float(meta.get("range_margin", 0.02))
        meta["source"] = f"the weights in {p.name}"
        try:
            net = cls(**arrays, metadata=meta, range_margin=margin)
        except ValueError as exc:
            raise ValueError(f"load network file {str(p)!r} is corrupt: {exc}") from None
        net.check_compatible(tire_name, sample_rate_hz, tire_fingerprint)
        return net

    # --- torch twin ------------------------------------------------------------------

    def to_torch(self) -> Any:
        """The same network as a torch module (float64), input and output in SI units."""
        import torch

        return _TorchLoadNet.build(torch, self)


def load_shipped(tire_name: str, sample_rate_hz: float = 1000.0,
                 tire_fingerprint: Mapping[str, float] | None = None, *,
                 family: bool = True) -> LoadNetwork:
    """The shipped weights for a tire (preset name) and sample rate: the member of the
    family (:data:`SHIPPED_RATES`) nearest to the rate among those shipped for this tire
    (``family=False``: that rate exactly).

    Raises:
        ValueError: no weights ship for this tire and rate (the message lists those that
            do), or their metadata does not match.
    """
    rate = float(sample_rate_hz)
    if family:  # the nearest member that ships for this tire
        have = tuple(r for r in SHIPPED_RATES if shipped_path(tire_name, r).is_file())
        rate = family_rate(sample_rate_hz, have) if have else rate
    p = shipped_path(tire_name, rate)
    if not p.is_file():
        have = sorted(f.name for f in DATA_DIR.glob("load_net_*.npz"))
        raise ValueError(f"no shipped load network for tire {tire_name!r} at "
                         f"{float(sample_rate_hz):g} Hz (shipped: {have}); train one with "
                         f"tire-env retrain-load --vehicle {tire_name} --sample-rate "
                         f"{float(sample_rate_hz):g}")
    return LoadNetwork.load(p, tire_name=tire_name, sample_rate_hz=rate,
                            tire_fingerprint=tire_fingerprint)


# --- training --------------------------------------------------------------------------


class _TorchLoadNet:
    """Builder of the torch twin (kept out of module scope so torch stays optional)."""

    @staticmethod
    def build(torch: Any, net: LoadNetwork) -> Any:
        nn = torch.nn

        class Net(nn.Module):
            def __init__(self) -> None:
                super().__init__()
                self.hidden = nn.Linear(net.n_inputs, net.hidden).double()
                self.out = nn.Linear(net.hidden, 1).double()
                self.register_buffer("x_mean", torch.tensor(net.x_mean))
                self.register_buffer("x_scale", torch.tensor(net.x_scale))
                self.register_buffer("y_mean", torch.tensor(net.y_mean))
                self.register_buffer("y_scale", torch.tensor(net.y_scale))
                with torch.no_grad():
                    self.hidden.weight.copy_(torch.tensor(net.w1))
                    self.hidden.bias.copy_(torch.tensor(net.b1))
                    self.out.weight.copy_(torch.tensor(net.w2[None, :]))
                    self.out.bias.copy_(torch.tensor([net.b2]))

            def forward(self, x: Any) -> Any:
                z = torch.sigmoid(self.hidden((x - self.x_mean) / self.x_scale))
                return self.out(z).squeeze(-1) * self.y_scale + self.y_mean

        return Net()


def train_load_network(length: Any, speed: Any, load: Any, *, pressure: Any = None,
                       hidden: int = 10, seed: int = 0, holdout: float = 0.2,
                       restarts: int = 4, max_iterations: int = 400, patience: int = 25,
                       weight_decay: float = 1e-5, metadata: Mapping[str, Any] | None = None
                       ) -> tuple[LoadNetwork, dict[str, Any]]:
    """Train the load network (torch, Levenberg–Marquardt, early stopping).

    Args:
        length: length parameters [m] (one per training point, e.g. per revolution).
        speed: speeds [m/s].
        load: true normal loads [N].
        pressure: inflation pressures [Pa] for a three-input network.
        hidden: hidden neurons (the paper: 10).
        seed: seeds the hold-out split and the initial weights.
        holdout: fraction of the points held out for early stopping [-].
        restarts: independent initialisations; the best on the held-out part is kept.
        max_iterations: Levenberg–Marquardt iterations per restart.
        patience: stop when the held-out error has not improved for this many iterations.
        weight_decay: L2 penalty on the normalised weights [-]. Without it the net
            fits the test clusters and bends freely between them (at 2500 and 3500 N,
            between the trailer's load levels, errors reach ~10 %); 1e-5 keeps the map
            smooth there and costs nothing at the clusters.
        metadata: stored with the weights (tire, sample rate, ...).

    Returns:
        (network, report) with the held-out and training RMS errors [N] and iterations.
    """
    import torch

    cols = [np.asarray(length, dtype=float).ravel(), np.asarray(speed, dtype=float).ravel()]
    if pressure is not None:
        cols.append(np.broadcast_to(np.asarray(pressure, dtype=float), cols[0].shape).ravel())
    y = np.asarray(load, dtype=float).ravel()
    for name, c in zip(INPUTS, cols, strict=False):
        if c.shape != y.shape:
            raise ValueError(f"{name} has {c.size} values but load has {y.size}")
        if not np.all(np.isfinite(c)):
            raise ValueError(f"{name} must be finite")
    if not np.all(np.isfinite(y)):
        raise ValueError("load must be finite")
    if y.size < 8:
        raise ValueError(f"need at least 8 training points, got {y.size}")
    if not 0.0 < holdout < 0.5:
        raise ValueError(f"holdout={holdout!r} is out of range; allowed (0, 0.5)")
    if isinstance(hidden, bool) or not isinstance(hidden, int) or not 1 <= hidden <= 64:
        raise ValueError(f"hidden={hidden!r} is not valid; allowed an integer in [1, 64]")
    x = np.stack(cols, axis=1)
    rng = np.random.default_rng(seed)
    order = rng.permutation(y.size)
    n_hold = max(1, int(round(holdout * y.size)))
    hold, fit = np.sort(order[:n_hold]), np.sort(order[n_hold:])
    x_mean, x_scale = x[fit].mean(axis=0), x[fit].std(axis=0)
    x_scale = np.where(x_scale > 0.0, x_scale, 1.0)
    y_mean, y_scale = float(y[fit].mean()), float(y[fit].std()) or 1.0
    xn = torch.tensor((x - x_mean) / x_scale, dtype=torch.float64)
    yn = torch.tensor((y - y_mean) / y_scale, dtype=torch.float64)
    fit_t, hold_t = torch.tensor(fit), torch.tensor(hold)
    k = x.shape[1]
    gen = torch.Generator().manual_seed(int(seed))
    best: tuple[float, np.ndarray, int] | None = None
    for _ in range(max(1, restarts)):
        theta0 = _init_params(torch, gen, k, hidden)
        theta, hold_mse, iters = _levenberg_marquardt(
            torch, theta0, xn[fit_t], yn[fit_t], xn[hold_t], yn[hold_t], k, hidden,
            max_iterations, patience, weight_decay)
        if best is None or hold_mse < best[0]:
            best = (hold_mse, theta, iters)
    assert best is not None
    w1, b1, w2, b2 = _unpack(best[1], k, hidden)
    net = LoadNetwork(w1, b1, w2, b2, x_mean, x_scale, y_mean, y_scale, x[fit].min(axis=0),
                      x[fit].max(axis=0), metadata={
                          **dict(metadata or {}), "inputs": list(INPUTS[:k]), "hidden": hidden,
                          "seed": int(seed), "holdout": holdout,
                          "training_points": int(y.size)})
    pred, _ = net.predict(*[x[:, j] for j in range(k)])
    report = {
        "fit_rms_n": float(np.sqrt(np.mean((pred[fit] - y[fit]) ** 2))),
        "holdout_rms_n": float(np.sqrt(np.mean((pred[hold] - y[hold]) ** 2))),
        "iterations": int(best[2]),
        "points": int(y.size),
    }
    net.metadata["training_fit"] = report
    return net, report


def _init_params(torch: Any, gen: Any, k: int, hidden: int) -> Any:
    # hidden units spread over the normalised input range (Nguyen–Widrow in spirit)
    w1 = torch.randn(hidden, k, generator=gen, dtype=torch.float64) * 1.5
    b1 = (torch.rand(hidden, generator=gen, dtype=torch.float64) * 2.0 - 1.0) * 1.5
    w2 = torch.randn(hidden, generator=gen, dtype=torch.float64) / math.sqrt(hidden)
    b2 = torch.zeros(1, dtype=torch.float64)
    return torch.cat([w1.ravel(), b1, w2, b2])


def _unpack(theta: Any, k: int, hidden: int) -> tuple[Any, Any, Any, Any]:
    n1 = hidden * k
    w1 = theta[:n1].reshape(hidden, k)
    b1 = theta[n1:n1 + hidden]
    w2 = theta[n1 + hidden:n1 + 2 * hidden]
    b2 = theta[n1 + 2 * hidden]
    return w1, b1, w2, b2


def _levenberg_marquardt(torch: Any, theta: Any, x: Any, y: Any, xh: Any, yh: Any, k: int,
                         hidden: int, max_iterations: int, patience: int, weight_decay: float
                         ) -> tuple[np.ndarray, float, int]:
    """Levenberg–Marquardt on the normalised problem with early stopping (MATLAB's trainlm
    with a validation stop); returns the best parameters on the held-out part.

    Minimises mean((ŷ − y)²) + λ·|θ|² (output bias excluded) with the analytic Jacobian
    of the one-hidden-layer network.
    """
    n = len(y)
    n_w = theta.numel()
    lam = weight_decay
    scale = 1.0 / math.sqrt(n)
    pen = torch.ones(n_w, dtype=torch.float64) * math.sqrt(lam)
    pen[-1] = 0.0

    def forward(th: Any, xx: Any) -> tuple[Any, Any, Any]:
        w1, b1, w2, b2 = _unpack(th, k, hidden)
        s = torch.sigmoid(xx @ w1.T + b1)
        return s @ w2 + b2, s, w2

    def residual(th: Any) -> Any:
        pred, _, _ = forward(th, x)
        return torch.cat([(pred - y) * scale, pen * th])

    def jacobian(th: Any) -> Any:
        _, s, w2 = forward(th, x)
        ds = s * (1.0 - s) * w2  # ∂ŷ/∂z_j, (n, H)
        d_w1 = (ds[:, :, None] * x[:, None, :]).reshape(n, hidden * k)
        jd = torch.cat([d_w1, ds, s, torch.ones(n, 1, dtype=torch.float64)], dim=1) * scale
        return torch.cat([jd, torch.diag(pen)], dim=0)

    def hold_mse(th: Any) -> float:
        pred, _, _ = forward(th, xh)
        return float(torch.mean((pred - yh) ** 2))

    mu = 1e-3
    eye = torch.eye(n_w, dtype=torch.float64)
    r = residual(theta)
    cost = float(r @ r)
    best_theta, best_hold, since, it = theta.clone(), hold_mse(theta), 0, 0
    for it in range(1, max_iterations + 1):  # noqa: B007
        jac = jacobian(theta)
        g = jac.T @ r
        h = jac.T @ jac
        improved = False
        while mu < 1e10:
            step = torch.linalg.solve(h + mu * eye, g)
            cand = theta - step
            rc = residual(cand)
            cc = float(rc @ rc)
            if cc < cost:
                theta, r, cost, improved = cand, rc, cc, True
                mu = max(mu * 0.1, 1e-12)
                break
            mu *= 10.0
        if not improved:
            break
        hm = hold_mse(theta)
        if hm < best_hold * (1.0 - 1e-9):
            best_theta, best_hold, since = theta.clone(), hm, 0
        else:
            since += 1
            if since >= patience:
                break
    return best_theta.numpy().copy(), best_hold, it

"""A small, slow, independent reference of MATLAB's fuzzy inference, written from the Fuzzy Logic
Toolbox documentation (membership function definitions, evalfis, defuzz). Only for tests."""

from __future__ import annotations

import numpy as np


def _seg(x, cond, val, out):
    out = np.where(cond, val, out)
    return out


def mf(kind: str, p, x):
    x = np.asarray(x, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        if kind == "trimf":
            a, b, c = p
            y = np.zeros_like(x)
            if a != b:
                y = _seg(x, (a < x) & (x < b), (x - a) / (b - a), y)
            if b != c:
                y = _seg(x, (b < x) & (x < c), (c - x) / (c - b), y)
            return _seg(x, x == b, 1.0, y)
        if kind == "trapmf":
            a, b, c, d = p
            y1 = np.where(x >= b, 1.0, 0.0)
            if a != b:
                y1 = _seg(x, (a <= x) & (x < b), (x - a) / (b - a), y1)
            y2 = np.where(x <= c, 1.0, 0.0)
            if c != d:
                y2 = _seg(x, (c < x) & (x <= d), (d - x) / (d - c), y2)
            return np.minimum(y1, y2)
        if kind == "gaussmf":
            s, c = p
            return np.exp(-((x - c) ** 2) / (2 * s**2))
        if kind == "gauss2mf":
            s1, c1, s2, c2 = p
            y1 = np.where(x <= c1, np.exp(-((x - c1) ** 2) / (2 * s1**2)), 1.0)
            y2 = np.where(x >= c2, np.exp(-((x - c2) ** 2) / (2 * s2**2)), 1.0)
            return y1 * y2
        if kind == "gbellmf":
            a, b, c = p
            t = ((x - c) / a) ** 2
            y = 1.0 / (1.0 + t**b)
            if b == 0:
                y = np.where(t == 0, 0.5, y)
            elif b < 0:
                y = np.where(t == 0, 0.0, y)
            return y
        if kind == "sigmf":
            a, c = p
            return 1.0 / (1.0 + np.exp(-a * (x - c)))
        if kind == "dsigmf":
            return np.abs(mf("sigmf", p[:2], x) - mf("sigmf", p[2:], x))
        if kind == "psigmf":
            return mf("sigmf", p[:2], x) * mf("sigmf", p[2:], x)
        if kind == "smf":
            a, b = p
            if a >= b:
                return (x >= (a + b) / 2).astype(float)
            m = (a + b) / 2
            y = np.where(x <= a, 0.0, 1.0)
            y = _seg(x, (a < x) & (x <= m), 2 * ((x - a) / (b - a)) ** 2, y)
            return _seg(x, (m < x) & (x <= b), 1 - 2 * ((x - b) / (b - a)) ** 2, y)
        if kind == "zmf":
            a, b = p
            if a >= b:
                return (x <= (a + b) / 2).astype(float)
            m = (a + b) / 2
            y = np.where(x <= a, 1.0, 0.0)
            y = _seg(x, (a < x) & (x <= m), 1 - 2 * ((x - a) / (b - a)) ** 2, y)
            return _seg(x, (m < x) & (x <= b), 2 * ((x - b) / (b - a)) ** 2, y)
        if kind == "pimf":
            return mf("smf", p[:2], x) * mf("zmf", p[2:], x)
        if kind == "linzmf":
            a, b = p
            if a == b:
                return (x < a).astype(float)
            return np.clip((b - x) / (b - a), 0.0, 1.0)
        if kind == "linsmf":
            a, b = p
            if a == b:
                return (x >= a).astype(float)
            return np.clip((x - a) / (b - a), 0.0, 1.0)
    raise ValueError(kind)


AND = {"min": np.minimum.reduce, "prod": np.multiply.reduce}


def _or(method, vals):
    out = vals[0]
    for v in vals[1:]:
        out = max(out, v) if method == "max" else out + v - out * v
    return out


def firing_strengths(fis, x):
    """Each rule's firing strength (times its weight) at inputs ``x``."""
    ins, rules = fis.inputs, fis.rules
    and_m, or_m = fis.methods[:2]
    firing = []
    for r in rules:
        vals = []
        for v, xi, k in zip(ins, x, r.antecedent, strict=True):
            if k == 0:
                vals.append(1.0 if r.connection == "and" else 0.0)
                continue
            f = v.mfs[abs(k) - 1]
            mu = float(mf(f.type, f.params, xi))
            vals.append(1.0 - mu if k < 0 else mu)
        w = float(AND[and_m](np.array(vals))) if r.connection == "and" else _or(or_m, vals)
        firing.append(w * r.weight)
    return np.array(firing)


def aggregate(fis, firing, o):
    """The sample points and aggregated output set of Mamdani output ``o``."""
    v = fis.outputs[o]
    imp_m, agg_m = fis.methods[2:4]
    xs = np.linspace(*v.range, fis.num_samples)
    agg = None
    for w, r in zip(firing, fis.rules, strict=True):
        k = r.consequent[o]
        if k == 0:
            s = np.zeros_like(xs)
        else:
            f = v.mfs[abs(k) - 1]
            s = mf(f.type, f.params, xs)
            s = 1 - s if k < 0 else s
        s = np.minimum(w, s) if imp_m == "min" else w * s
        if agg is None:
            agg = s
        elif agg_m == "max":
            agg = np.maximum(agg, s)
        elif agg_m == "sum":
            agg = agg + s
        else:
            agg = agg + s - agg * s
    return xs, agg


def evalfis(fis, x):
    """MATLAB's evalfis for a FuzzySystem ``fis`` (read through its public inspection API)."""
    outs, rules = fis.outputs, fis.rules
    dfz = fis.methods[4]
    firing = firing_strengths(fis, x)
    y = np.empty(len(outs))
    for o, v in enumerate(outs):
        lo, hi = v.range
        if firing.sum() == 0:
            y[o] = (lo + hi) / 2
            continue
        if fis.kind == "sugeno":
            z = []
            for r in rules:
                k = r.consequent[o]
                if k == 0:
                    z.append(0.0)
                    continue
                f = v.mfs[k - 1]
                z.append(
                    f.params[0] if f.type == "constant" else np.dot(f.params[:-1], x) + f.params[-1]
                )
            total = np.dot(firing, z)
            y[o] = total if dfz == "wtsum" else total / firing.sum()
            continue
        xs, agg = aggregate(fis, firing, o)
        y[o] = defuzz(xs, agg, dfz, (lo + hi) / 2)
    return y


def defuzz(xs, mu, method, empty):
    total = mu.sum()
    if total == 0:
        return empty
    if method == "centroid":
        return float((xs * mu).sum() / total)
    if method == "bisector":
        k = int(np.argmax(np.cumsum(mu) >= total / 2))
        return float(xs[k])
    peak = np.flatnonzero(mu == mu.max())
    if method == "mom":
        return float(xs[0] + (xs[1] - xs[0]) * peak.mean())
    mags = np.abs(xs[peak])
    if method == "som":
        return float(xs[peak[np.argmin(mags)]])
    return float(xs[peak[np.argmax(mags)]])


def skfuzzy_paper(n_error: int, n_effort: int, n_out: int):
    """The paper's system (SPEC §6) in scikit-fuzzy's control API, on universes of the given
    sizes; returns a ``ControlSystemSimulation``."""
    import skfuzzy as fuzz
    from skfuzzy import control as ctrl

    err = ctrl.Antecedent(np.linspace(-np.pi, np.pi, n_error), "error")
    eff = ctrl.Antecedent(np.linspace(0, 100, n_effort), "effort")
    lam = ctrl.Consequent(np.linspace(0, 15, n_out), "lambda")
    err["NH"] = fuzz.zmf(err.universe, -0.06, -0.04)
    err["M"] = fuzz.gbellmf(err.universe, 0.05, 3, 0)
    err["PH"] = fuzz.smf(err.universe, 0.04, 0.06)
    eff["Low"] = fuzz.trapmf(eff.universe, [0, 0, 20, 40])
    eff["Medium"] = fuzz.trapmf(eff.universe, [20, 40, 60, 80])
    eff["High"] = fuzz.trapmf(eff.universe, [60, 80, 100, 100])
    for name, c in (("Low", 0), ("Medium", 7.5), ("High", 15)):
        lam[name] = fuzz.gbellmf(lam.universe, 2.5, 2, c)
    rules = [
        ctrl.Rule(err["PH"], lam["High"]),
        ctrl.Rule(err["NH"], lam["High"]),
        ctrl.Rule(err["M"] & eff["High"], lam["Low"]),
        ctrl.Rule(err["M"] & eff["Medium"], lam["Medium"]),
        ctrl.Rule(err["M"] & eff["Low"], lam["High"]),
    ]
    return ctrl.ControlSystemSimulation(ctrl.ControlSystem(rules))

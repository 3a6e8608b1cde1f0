#!/usr/bin/env python3
"""The analysis of a coteach study, from its exported CSV files.

Prints what the server's analysis page shows: the descriptive table by condition with 95%
intervals, the study's declared hypotheses (read from datapackage.json) one-sided in their
declared direction with the declared correction and effect sizes, the robustness
checks (Welch, Mann-Whitney U, ANOVA, Kruskal-Wallis) and the primary linear mixed model
    performance_ratio ~ condition + configuration + position + (1 | participant)
fitted by REML. The unit of the hypotheses is the participant; only completers (participants who
finished every round and the questionnaire, stage `completion` or `done`) and no excluded
participant count, as on the server.

    python3 analysis.py [EXPORT_DIR] [--simulated exclude|include|only] [--json]

Without EXPORT_DIR it reads the export it sits in (the folder of this script).

The participants are the export's (datapackage.json's `selection`: study version, phase,
simulated ones), which `coteach export --version --phase --simulated` or the dashboard's
filter chose; the output names them. `--simulated` only narrows them further.

Needs pandas, scipy and statsmodels (pip install pandas statsmodels).
"""
import argparse
import json
import math
import os
import sys
import warnings

import numpy as np
import pandas as pd
from scipy import stats
import statsmodels.formula.api as smf

FINISHED = {"completion", "done"}
# Participant means summed in different orders differ in the last bits: values this close
# are one tie, as the server ranks them.
TIE = 1e-9


def read(directory, name):
    return pd.read_csv(f"{directory}/{name}", dtype=str, keep_default_na=False)


def num(s):
    return pd.to_numeric(s.replace("NA", np.nan))


def describe(v):
    v = np.asarray(v, dtype=float)
    n = len(v)
    out = {"n": n, "mean": None, "sd": None, "se": None, "median": None, "ci_low": None, "ci_high": None}
    if n == 0:
        return out
    out["mean"] = float(v.mean())
    out["median"] = float(np.median(v))
    if n > 1:
        sd = float(v.std(ddof=1))
        se = sd / math.sqrt(n)
        half = se * stats.t.ppf(0.975, n - 1)
        out.update(sd=sd, se=se, ci_low=out["mean"] - half, ci_high=out["mean"] + half)
    return out


def spread_free(g):
    """Every value within TIE of the group's mean: no spread (sums in another order)."""
    g = np.asarray(g, dtype=float)
    return bool(np.all(np.abs(g - g.mean()) <= TIE))


def contrast(groups, c):
    """Welch-type test of sum c_i mean_i > 0 with Satterthwaite df; one-sided p."""
    if len(groups) != len(c) or any(len(g) < 2 for g in groups):
        return None
    est = var = den = 0.0
    for g, ci in zip(groups, c):
        g = np.asarray(g, dtype=float)
        v = ci * ci * g.var(ddof=1) / len(g)
        est += ci * g.mean()
        var += v
        den += v * v / (len(g) - 1)
    if not var > 0 or all(spread_free(g) for g in groups):
        return None
    se = math.sqrt(var)
    df = var * var / den
    t = est / se
    half = se * stats.t.ppf(0.975, df)
    return {"estimate": est, "ci_low": est - half, "ci_high": est + half, "t": t, "df": df,
            "p_one_sided": float(min(max(stats.t.sf(t, df), 0.0), 1.0)), "p_adjusted": None, "as_predicted": bool(est > 0)}


def adjust(correction, p):
    if correction == "holm":
        return holm(p)
    if correction == "bonferroni":
        return [min(1.0, x * len(p)) for x in p]
    return list(p)


def standardised_contrast(groups, c):
    """Hedges' g (one condition against one) or the standardised contrast: the contrast over
    the pooled within-condition SD, times J = 1 - 3/(4 df - 1); 95% normal-approximation
    interval with se = J sqrt(sum c^2/n + delta^2/(2 df)) (Hedges and Olkin)."""
    if len(groups) != len(c) or any(len(g) < 2 for g in groups):
        return None
    groups = [np.asarray(g, dtype=float) for g in groups]
    psi = sum(ci * g.mean() for g, ci in zip(groups, c))
    ss = sum((len(g) - 1) * g.var(ddof=1) for g in groups)
    df = sum(len(g) for g in groups) - len(groups)
    sd = math.sqrt(ss / df)
    if not sd > 0:
        return None
    delta = psi / sd
    j = 1 - 3 / (4 * df - 1)
    se = j * math.sqrt(sum(ci * ci / len(g) for g, ci in zip(groups, c)) + delta * delta / (2 * df))
    z = stats.norm.ppf(0.975)
    g = j * delta
    kind = "hedges_g" if len(groups) == 2 and c[0] == 1.0 and c[1] == -1.0 else "standardised_contrast"
    return {"kind": kind, "estimate": g, "se": se, "ci_low": g - z * se, "ci_high": g + z * se, "df": float(df)}


def declared(directory):
    """The study's declared hypotheses and analysis plan, from datapackage.json."""
    with open(f"{directory}/datapackage.json", encoding="utf-8") as f:
        package = json.load(f)
    return package["analysis"]


def exported_selection(directory):
    """Which participants the export holds, as datapackage.json names them (version, phase,
    simulated, how many): the server kept exactly these, under the dashboard's filter, so
    the analysis takes them as they are and filters no phase or version again. An export
    written before it named its selection is taken as people only."""
    with open(f"{directory}/datapackage.json", encoding="utf-8") as f:
        package = json.load(f)
    return package.get("selection") or {"version": None, "phase": None, "simulated": "exclude", "participants": None,
                                        "description": "not named by the export (people only assumed)"}


def measure_values(per, measure):
    """Each participant's value of a hypothesis's measure (NaN when they have none)."""
    if measure["kind"] == "performance_ratio":
        return per["ratio"]
    if measure["kind"] == "strategy_accuracy":
        return per["accuracy"]
    scales = measure["scales"]
    if any(s not in per for s in scales):
        return pd.Series(np.nan, index=per.index)
    return per[scales].mean(axis=1, skipna=False)


def group_text(g):
    return g[0] if len(g) == 1 else f"mean({', '.join(g)})"


def test_hypothesis(h, per):
    """Each comparison a one-sided contrast of equally weighted condition means; with several
    (than_each) an intersection-union test, the hypothesis's p the largest."""
    column = measure_values(per, h["measure"])

    def values(c):
        v = column[per["condition"] == c]
        return v.dropna().values

    names = list(h["better"])
    for g in h["than"]:
        names += [c for c in g if c not in names]
    data = {c: values(c) for c in names}
    comparisons = []
    for group in h["than"]:
        weights = [(c, 1.0 / len(h["better"])) for c in h["better"]] + [(c, -1.0 / len(group)) for c in group]
        gs = [data[c] for c, _ in weights]
        cs = [w for _, w in weights]
        pooled = lambda side: np.concatenate([data[c] for c in side]) if side else np.array([])
        comparisons.append({"test": f"{group_text(h['better'])} > {group_text(group)}", "weights": [[c, w] for c, w in weights],
                            "contrast": contrast(gs, cs), "effect": standardised_contrast(gs, cs),
                            "two_groups": two_groups(pooled(h["better"]), pooled(group))})
    primary = None
    if comparisons and all(c["contrast"] for c in comparisons):
        primary = dict(max((c["contrast"] for c in comparisons), key=lambda t: t["p_one_sided"]))
    groups = [data[c] for c in names]
    return {"id": h["id"], "groups": [describe(g) for g in groups], "comparisons": comparisons, "primary": primary,
            "many_groups": many_groups(groups) if len(groups) >= 3 else None, "supported": False}


def holm(p):
    order = sorted(range(len(p)), key=lambda i: (p[i], i))
    adjusted, running = [0.0] * len(p), 0.0
    for rank, i in enumerate(order):
        running = max(running, min(1.0, (len(p) - rank) * p[i]))
        adjusted[i] = running
    return adjusted


def snap_ties(values):
    """Each value replaced by the first of its tie group (sorted, within TIE of it)."""
    v = np.asarray(values, dtype=float)
    out = v.copy()
    order = np.argsort(v, kind="stable")
    i = 0
    while i < len(order):
        j = i
        while j + 1 < len(order) and abs(v[order[j + 1]] - v[order[i]]) <= TIE:
            j += 1
        out[order[i:j + 1]] = v[order[i]]
        i = j + 1
    return out


def two_groups(a, b):
    if len(a) < 2 or len(b) < 2:
        return None
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    na, nb = len(a), len(b)
    va, vb = a.var(ddof=1) / na, b.var(ddof=1) / nb
    flat = spread_free(a) and spread_free(b)
    if va + vb > 0 and not flat:
        t = (a.mean() - b.mean()) / math.sqrt(va + vb)
        df = (va + vb) ** 2 / (va * va / (na - 1) + vb * vb / (nb - 1))
        p = 2 * stats.t.sf(abs(t), df)
    else:
        t, df, p = 0.0, na + nb - 2.0, 1.0 if abs(a.mean() - b.mean()) <= TIE else 0.0
    pooled = math.sqrt(((na - 1) * a.var(ddof=1) + (nb - 1) * b.var(ddof=1)) / (na + nb - 2))
    d = (a.mean() - b.mean()) / pooled if pooled > 0 and not flat else 0.0
    snapped = snap_ties(np.concatenate([a, b]))
    sa, sb = snapped[:na], snapped[na:]
    if np.ptp(snapped) > 0:
        mw = stats.mannwhitneyu(sa, sb, alternative="two-sided", method="asymptotic", use_continuity=True)
        u, mwp = float(mw.statistic), float(mw.pvalue)
    else:
        u, mwp = na * nb / 2.0, 1.0
    return {"welch_t": t, "welch_df": df, "welch_p": float(min(max(p, 0), 1)), "hedges_g": d * (1 - 3 / (4 * (na + nb) - 9)),
            "mann_whitney_u": u, "mann_whitney_p": min(max(mwp, 0.0), 1.0), "rank_biserial": 2 * u / (na * nb) - 1}


def many_groups(groups):
    if len(groups) < 2 or any(len(g) == 0 for g in groups):
        return None
    groups = [np.asarray(g, dtype=float) for g in groups]
    allv = np.concatenate(groups)
    n, k = len(allv), len(groups)
    if n <= k:
        return None
    grand = allv.mean()
    ssb = sum(len(g) * (g.mean() - grand) ** 2 for g in groups)
    ssw = sum(((g - g.mean()) ** 2).sum() for g in groups)
    # Spread within the tie tolerance is none, as on the server.
    if all(abs(g.mean() - grand) <= TIE for g in groups):
        ssb = 0.0
    if all(np.all(np.abs(g - g.mean()) <= TIE) for g in groups):
        ssw = 0.0
    if ssw > 0:
        f = (ssb / (k - 1)) / (ssw / (n - k))
        p = stats.f.sf(f, k - 1, n - k)
    else:
        f, p = (math.inf, 0.0) if ssb > 0 else (0.0, 1.0)
    snapped = snap_ties(allv)
    parts = np.split(snapped, np.cumsum([len(g) for g in groups])[:-1])
    if np.ptp(snapped) > 0:
        h, kp = stats.kruskal(*parts)
    else:
        h, kp = 0.0, 1.0
    return {"anova_f": f, "anova_df_between": k - 1.0, "anova_df_within": n - float(k), "anova_p": float(min(max(p, 0), 1)),
            "eta_squared": ssb / (ssb + ssw) if ssb + ssw > 0 else 0.0, "kruskal_h": float(h), "kruskal_df": k - 1.0,
            "kruskal_p": float(min(max(kp, 0), 1)), "epsilon_squared": float(h) / (n - 1)}


def mixed_model(rounds, conditions):
    """REML fit; references: the first of `conditions` (the server's model order, from
    datapackage.json: a condition without demonstrations first), the configuration
    first in byte order of its name, the first position, as on the server."""
    d = rounds.dropna(subset=["ratio"]).copy()
    present = [c for c in conditions if (d["condition"] == c).any()]
    levels = {
        "condition": present,
        "configuration": sorted(d["configuration"].unique()),
        "position": sorted(d["position"].unique()),
    }
    # patsy takes a pandas Categorical's first category as the reference level.
    for column, cats in levels.items():
        d[column] = pd.Categorical(d[column], categories=cats)
    formula = "ratio ~ condition + configuration + position"
    fit = fit_mixedlm(smf.mixedlm(formula, d, groups=d["participant"]), reml=True)
    if fit is not None and float(fit.cov_re.values[0][0]) > 1e-8 * float(fit.scale):
        tau2, sigma2 = float(fit.cov_re.values[0][0]), float(fit.scale)
        # The fixed effects and their covariance by generalised least squares at the fitted
        # variances, as lme4 and the server compute them: statsmodels' own standard errors
        # come from a numerical Hessian that drifts near the boundary.
        x, y = np.asarray(fit.model.exog), np.asarray(fit.model.endog)
        xvx = np.zeros((x.shape[1], x.shape[1]))
        xvy = np.zeros(x.shape[1])
        for rows in fit.model.row_indices.values():
            xi, yi = x[rows], y[rows]
            shrink = tau2 / (sigma2 + len(rows) * tau2)
            si, sy = xi.sum(axis=0), yi.sum()
            xvx += (xi.T @ xi - shrink * np.outer(si, si)) / sigma2
            xvy += (xi.T @ yi - shrink * si * sy) / sigma2
        cov = np.linalg.inv(xvx)
        params = pd.Series(cov @ xvy, index=fit.fe_params.index)
        bse = pd.Series(np.sqrt(np.diag(cov)), index=fit.fe_params.index)
    else:
        # No participant variance: REML's optimum is on the boundary tau2 = 0, where the
        # model is ordinary least squares (lme4 reports the same); statsmodels' MixedLM
        # fails or stops short there.
        ols = smf.ols(formula, d).fit()
        params, bse = ols.params, ols.bse
        tau2, sigma2 = 0.0, float(ols.scale)
    z975 = stats.norm.ppf(0.975)
    fixed = []
    for name, e, s in zip(params.index, params.values, bse.values):
        # "condition[T.easy]" is the server's "conditioneasy".
        term = "(Intercept)" if name == "Intercept" else name.replace("[T.", "").rstrip("]")
        fixed.append({"term": term, "estimate": float(e), "se": float(s), "z": float(e / s), "p": float(2 * stats.norm.sf(abs(e / s))),
                      "ci_low": float(e - z975 * s), "ci_high": float(e + z975 * s)})
    return {"n_observations": int(len(d)), "n_groups": int(d["participant"].nunique()), "fixed": fixed,
            "tau2": tau2, "sigma2": sigma2, "icc": tau2 / (tau2 + sigma2)}


# A round at or above this ratio is at the ceiling (the optimum, up to the last bits).
CEILING = 1 - 1e-9


def model_frame(rounds, conditions):
    """The rounds with a ratio, the factors' levels as the server orders them (see mixed_model)."""
    d = rounds.dropna(subset=["ratio"]).copy()
    present = [c for c in conditions if (d["condition"] == c).any()]
    levels = {
        "condition": present,
        "configuration": sorted(d["configuration"].unique()),
        "position": sorted(d["position"].unique()),
    }
    for column, cats in levels.items():
        d[column] = pd.Categorical(d[column], categories=cats)
    return d.reset_index(drop=True)


def server_term(name):
    """patsy's "condition[T.easy]:configuration[T.robot_solo]" is the server's (and R's)
    "conditioneasy:configurationrobot_solo"."""
    return "(Intercept)" if name == "Intercept" else name.replace("[T.", "").replace("]", "")


def design(d, interaction):
    """The fixed-effects design of the primary model, or with `interaction` of the secondary
    one; a condition x configuration cell without rounds is a column of zeros, left out as
    lme4 and the server leave it out."""
    import patsy
    formula = "ratio ~ condition * configuration + position" if interaction else "ratio ~ condition + configuration + position"
    y, x = patsy.dmatrices(formula, d, return_type="dataframe")
    x = x.loc[:, (x != 0).any(axis=0)]
    # The server's order: the main effects, then the interaction columns.
    main = [c for c in x.columns if ":" not in c]
    x = x[main + [c for c in x.columns if ":" in c]]
    x.columns = [server_term(c) for c in x.columns]
    return y.iloc[:, 0], x


def fit_mixedlm(model, reml):
    """statsmodels' fit with the highest likelihood of three optimisers: L-BFGS at its
    defaults stops (or fails on a singular step) while the variances still move in the sixth
    digit, BFGS to a gradient of 1e-10 can wander near the boundary. None when all fail."""
    best = None
    for method, options in ((["lbfgs"], {}), (["bfgs"], {"gtol": 1e-10}), (["powell"], {"xtol": 1e-10, "ftol": 1e-14})):
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                fit = model.fit(reml=reml, method=method, **options)
        except (np.linalg.LinAlgError, ValueError):
            continue
        if np.isfinite(fit.llf) and (best is None or fit.llf > best.llf):
            best = fit
    return best


def ml_deviance(y, x, groups):
    """-2 log L of the ML fit (statsmodels MixedLM, reml=False), and its participant variance;
    on the boundary (no participant variance) ordinary least squares' ML deviance."""
    from statsmodels.regression.mixed_linear_model import MixedLM
    fit = fit_mixedlm(MixedLM(y, x, groups=groups), reml=False)
    n = len(y)
    beta, *_ = np.linalg.lstsq(np.asarray(x), np.asarray(y), rcond=None)
    rss = float(((np.asarray(y) - np.asarray(x) @ beta) ** 2).sum())
    ols = n * (math.log(2 * math.pi * rss / n) + 1)
    if fit is None or not float(fit.cov_re.values[0][0]) > 1e-8 * float(fit.scale):
        return ols, 0.0
    return min(-2 * float(fit.llf), ols), float(fit.cov_re.values[0][0])


def reml_fixed(y, x, groups):
    """REML fit (statsmodels MixedLM) and the fixed effects by generalised least squares at
    its variances, as mixed_model computes them."""
    from statsmodels.regression.mixed_linear_model import MixedLM
    fit = fit_mixedlm(MixedLM(y, x, groups=groups), reml=True)
    xs, ys = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    if fit is not None and float(fit.cov_re.values[0][0]) > 1e-8 * float(fit.scale):
        tau2, sigma2 = float(fit.cov_re.values[0][0]), float(fit.scale)
        xvx = np.zeros((xs.shape[1], xs.shape[1]))
        xvy = np.zeros(xs.shape[1])
        for rows in fit.model.row_indices.values():
            xi, yi = xs[rows], ys[rows]
            shrink = tau2 / (sigma2 + len(rows) * tau2)
            si, sy = xi.sum(axis=0), yi.sum()
            xvx += (xi.T @ xi - shrink * np.outer(si, si)) / sigma2
            xvy += (xi.T @ yi - shrink * si * sy) / sigma2
        cov = np.linalg.inv(xvx)
        params = cov @ xvy
    else:
        params, *_ = np.linalg.lstsq(xs, ys, rcond=None)
        sigma2 = float(((ys - xs @ params) ** 2).sum()) / (len(ys) - xs.shape[1])
        tau2 = 0.0
        cov = sigma2 * np.linalg.inv(xs.T @ xs)
    z975 = stats.norm.ppf(0.975)
    fixed = []
    for name, e, s in zip(x.columns, params, np.sqrt(np.diag(cov))):
        fixed.append({"term": name, "estimate": float(e), "se": float(s), "z": float(e / s), "p": float(2 * stats.norm.sf(abs(e / s))),
                      "ci_low": float(e - z975 * s), "ci_high": float(e + z975 * s)})
    return {"n_observations": int(len(ys)), "n_groups": int(pd.Series(groups).nunique()), "fixed": fixed,
            "tau2": tau2, "sigma2": sigma2, "icc": tau2 / (tau2 + sigma2)}


def interaction_test(rounds, conditions):
    """The secondary model with the condition x configuration interaction (REML), and the
    likelihood-ratio test against the primary model from both models' ML fits, as lme4's
    anova(primary, secondary). Returns it and the primary model's ML deviance and variance."""
    d = model_frame(rounds, conditions)
    groups = d["participant"].values
    y0, x0 = design(d, False)
    y1, x1 = design(d, True)
    if len(y1) <= x1.shape[1] or np.linalg.matrix_rank(np.asarray(x1)) < x1.shape[1]:
        return None, {}
    dev0, ml_tau2_0 = ml_deviance(y0, x0, groups)
    dev1, ml_tau2 = ml_deviance(y1, x1, groups)
    df = x1.shape[1] - x0.shape[1]
    chi2 = max(dev0 - dev1, 0.0)
    model = reml_fixed(y1, x1, groups)
    model.update(ml_deviance=dev1, ml_tau2=ml_tau2)
    return {"model": model, "likelihood_ratio": {"chi2": chi2, "df": float(df), "p": float(stats.chi2.sf(chi2, df))}}, {"ml_deviance": dev0, "ml_tau2": ml_tau2_0}


def reliability(survey):
    """Cronbach's alpha per scale over the participants who answered all its items (attention
    items in no scale), with Feldt's 95% interval."""
    items = survey[(survey["attention"] != "TRUE") & (survey["scale"] != "NA")]
    wide = items.pivot_table(index="participant", columns="item", values="scored", aggfunc="first")
    out = []
    for scale in dict.fromkeys(items["scale"]):
        names = list(dict.fromkeys(items.loc[items["scale"] == scale, "item"]))
        rows = wide[names].dropna().values.astype(float) if len(names) else np.empty((0, 0))
        k, n = len(names), len(rows)
        alpha = None
        if k >= 2 and n >= 3:
            total = rows.sum(axis=1).var(ddof=1)
            if total > 0:
                a = k / (k - 1) * (1 - rows.var(axis=0, ddof=1).sum() / total)
                df1, df2 = n - 1, (n - 1) * (k - 1)
                alpha = {"alpha": float(a), "ci_low": float(1 - (1 - a) * stats.f.ppf(0.975, df1, df2)),
                         "ci_high": float(1 - (1 - a) * stats.f.ppf(0.025, df1, df2))}
        out.append({"scale": scale, "items": k, "n": n, "alpha": alpha})
    return out


def ceiling(rounds, conditions):
    """Per condition: the completers' rounds with a ratio and the share of them at the ceiling."""
    d = rounds.dropna(subset=["ratio"])
    out = []
    for c in conditions:
        r = d.loc[d["condition"] == c, "ratio"].values
        out.append({"condition": c, "rounds": int(len(r)), "ceiling_share": float((r >= CEILING).mean()) if len(r) else None})
    return out


def analyse(directory, simulated):
    people = read(directory, "participants.csv")
    rounds = read(directory, "rounds.csv")
    survey = read(directory, "survey.csv")
    keep = (people["excluded"] == "FALSE") & (people["stage"].isin(FINISHED))
    if simulated == "exclude":
        keep &= people["simulated"] == "FALSE"
    elif simulated == "only":
        keep &= people["simulated"] == "TRUE"
    completers = people[keep]
    codes = set(completers["participant"])
    # The practice game is in rounds.csv too, flagged; the analysis is of the round games.
    rounds = rounds[rounds["participant"].isin(codes) & (rounds["practice"] == "FALSE")].copy()
    rounds["ratio"] = num(rounds["performance_ratio"])
    rounds["position"] = num(rounds["round"]).astype(int) + 1
    # The study's conditions in its order, as the server lists them (datapackage.json).
    plan = declared(directory)
    conditions = [c for c in plan["conditions"] if (rounds["condition"] == c).any()]
    model_levels = [c for c in plan["model_conditions"] if c in conditions]

    per = pd.DataFrame({"participant": completers["participant"].values, "condition": completers["condition"].values})
    ratio = rounds.dropna(subset=["ratio"]).groupby("participant")["ratio"].mean()
    answered = rounds[rounds["strategy_correct"] != "NA"]
    accuracy = answered.groupby("participant")["strategy_correct"].apply(lambda s: (s == "TRUE").mean())
    survey = survey[survey["participant"].isin(codes)].copy()
    survey["scored"] = num(survey["scored"])
    scale_means = survey.groupby(["participant", "scale"])["scored"].mean().unstack()
    per = per.join(ratio.rename("ratio"), on="participant").join(accuracy.rename("accuracy"), on="participant").join(scale_means, on="participant")
    scales = list(dict.fromkeys(survey["scale"]))

    def values(cond, column):
        rows = per[per["condition"].isin(cond)] if isinstance(cond, list) else per[per["condition"] == cond]
        return rows[column].dropna().values if column in rows else np.array([])

    out = {"n": int(len(per)), "conditions": []}
    for c in conditions:
        out["conditions"].append({"condition": c, "performance_ratio": describe(values(c, "ratio")),
                                  "strategy_accuracy": describe(values(c, "accuracy")),
                                  "scales": {s: describe(values(c, s)) for s in scales}})
    hypotheses = [test_hypothesis(h, per) for h in plan["hypotheses"]]
    tested = [h for h in hypotheses if h["primary"]]
    for h, p in zip(tested, adjust(plan["correction"], [h["primary"]["p_one_sided"] for h in tested])):
        h["primary"]["p_adjusted"] = p
        h["supported"] = bool(h["primary"]["as_predicted"] and p < plan["alpha"])
    out["hypotheses"] = hypotheses
    out["model"] = mixed_model(rounds, model_levels)
    out["interaction"], primary_ml = interaction_test(rounds, model_levels)
    out["model"].update(primary_ml)
    out["reliability"] = reliability(survey)
    out["ceiling"] = ceiling(rounds, conditions)
    return out


def fmt(x, digits=3):
    return "NA" if x is None else f"{x:.{digits}f}"


def report(r):
    print(f"Completers: n = {r['n']}\n")
    print(f"{'condition':<12} {'n':>4} {'mean':>7} {'95% CI':>18}   performance ratio")
    for c in r["conditions"]:
        d = c["performance_ratio"]
        print(f"{c['condition']:<12} {d['n']:>4} {fmt(d['mean']):>7} [{fmt(d['ci_low'])}, {fmt(d['ci_high'])}]")
    print()
    for h in r["hypotheses"]:
        p = h["primary"]
        if p is None:
            print(f"{h['id']}: not enough data")
            continue
        verdict = "opposite to the prediction" if not p["as_predicted"] else ("supported" if h["supported"] else "not significant")
        for c in h["comparisons"]:
            t, e = c["contrast"], c["effect"]
            effect = f", {e['kind']} {e['estimate']:.3f} [{e['ci_low']:.3f}, {e['ci_high']:.3f}]" if e else ""
            print(f"  {c['test']}: estimate {t['estimate']:.3f} [{t['ci_low']:.3f}, {t['ci_high']:.3f}], t({t['df']:.1f}) = {t['t']:.3f}, "
                  f"one-sided p = {t['p_one_sided']:.4f}{effect}")
        print(f"{h['id']}: one-sided p = {p['p_one_sided']:.4f}, adjusted p = {p['p_adjusted']:.4f}: {verdict}")
    m = r["model"]
    print(f"\nMixed model (REML), {m['n_observations']} rounds of {m['n_groups']} participants, ICC = {m['icc']:.3f}")
    for f in m["fixed"]:
        print(f"  {f['term']:<28} {f['estimate']:>8.4f} (SE {f['se']:.4f}) [{f['ci_low']:.4f}, {f['ci_high']:.4f}]")
    i = r.get("interaction")
    if i:
        lr = i["likelihood_ratio"]
        print(f"Condition x configuration: likelihood-ratio chi2({lr['df']:.0f}) = {lr['chi2']:.3f}, p = {lr['p']:.4f}")
    for rel in r.get("reliability", []):
        a = rel["alpha"]
        print(f"Cronbach's alpha, {rel['scale']} ({rel['items']} items, n = {rel['n']}): "
              + (f"{a['alpha']:.3f} [{a['ci_low']:.3f}, {a['ci_high']:.3f}]" if a else "NA"))
    for c in r.get("ceiling", []):
        print(f"Rounds at the ceiling, {c['condition']}: {fmt(c['ceiling_share'])} of {c['rounds']}")


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    # The script travels inside its export: run beside the data, it needs no directory.
    ap.add_argument("directory", nargs="?", default=os.path.dirname(os.path.abspath(__file__)),
                    help="the export's folder (default: the folder of this script)")
    ap.add_argument("--simulated", choices=["exclude", "include", "only"], default=None,
                    help="narrow the export's participants further; by default the export's own selection (datapackage.json)")
    ap.add_argument("--json", action="store_true", help="print the results as JSON")
    a = ap.parse_args()
    chosen = exported_selection(a.directory)
    # The export's own simulated filter, applied again, keeps every row it holds.
    simulated = a.simulated or chosen["simulated"]
    r = analyse(a.directory, simulated)
    narrowed = f"; narrowed to --simulated {simulated}" if simulated != chosen["simulated"] else ""
    r["selection"] = dict(chosen, simulated_analysed=simulated)
    if a.json:
        # Infinity and NaN are not JSON: null, as the server writes them.
        def finite(x):
            if isinstance(x, dict):
                return {k: finite(v) for k, v in x.items()}
            if isinstance(x, (list, tuple)):
                return [finite(v) for v in x]
            if isinstance(x, (float, np.floating)):
                return float(x) if math.isfinite(x) else None
            return x
        json.dump(finite(r), sys.stdout, indent=1, default=float)
        print()
    else:
        exported = "NA" if chosen["participants"] is None else chosen["participants"]
        print(f"Selection: {chosen['description']} ({exported} participants exported){narrowed}\n")
        report(r)


if __name__ == "__main__":
    main()

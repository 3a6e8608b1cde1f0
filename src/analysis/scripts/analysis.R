#!/usr/bin/env Rscript
# The analysis of a coteach study, from its exported CSV files.
#
# Prints what the server's analysis page shows: the descriptive table by condition with 95%
# intervals, the study's declared hypotheses (read from datapackage.json) one-sided in their
# declared direction with the declared correction and effect sizes, the robustness
# checks (Welch, Mann-Whitney U, ANOVA, Kruskal-Wallis) and the primary linear mixed model
#     performance_ratio ~ condition + configuration + position + (1 | participant)
# fitted by REML with lme4. The unit of the hypotheses is the participant; only completers
# (participants who finished every round and the questionnaire, stage `completion` or
# `done`) and no excluded participant count, as on the server.
#
#     Rscript analysis.R [EXPORT_DIR] [--simulated exclude|include|only] [--json]
#
# Without EXPORT_DIR it reads the export it sits in (the folder of this script).
#
# The participants are the export's (datapackage.json's `selection`: study version, phase,
# simulated ones), which `coteach export --version --phase --simulated` or the dashboard's
# filter chose; the output names them. `--simulated` only narrows them further.
#
# Needs lme4, lmerTest and jsonlite: install.packages(c("lme4", "lmerTest", "jsonlite")), or
# on Debian apt-get install r-cran-lme4 r-cran-lmertest r-cran-jsonlite.

suppressPackageStartupMessages(library(lme4))
suppressPackageStartupMessages(library(lmerTest))

args <- commandArgs(trailingOnly = TRUE)
# The script travels inside its export: run beside the data, it needs no directory.
positional <- args[!startsWith(args, "--") & !(seq_along(args) %in% (which(args == "--simulated") + 1))]
script <- sub("^--file=", "", grep("^--file=", commandArgs(trailingOnly = FALSE), value = TRUE))
directory <- if (length(positional) > 0) positional[1] else if (length(script) > 0) dirname(normalizePath(script[1])) else "."
# The participants are the export's, as datapackage.json names them (version, phase, simulated,
# how many): the server kept exactly these under the dashboard's filter, so no phase or version
# is filtered again here; --simulated only narrows them. An export written before it named its
# selection is taken as people only.
package <- jsonlite::fromJSON(file.path(directory, "datapackage.json"), simplifyVector = FALSE)
chosen <- package$selection
if (is.null(chosen)) chosen <- list(version = NULL, phase = NULL, simulated = "exclude", participants = NULL, description = "not named by the export (people only assumed)")
simulated <- chosen$simulated
if ("--simulated" %in% args) simulated <- args[which(args == "--simulated") + 1]
as_json <- "--json" %in% args
if (!as_json) {
  narrowed <- if (simulated != chosen$simulated) sprintf("; narrowed to --simulated %s", simulated) else ""
  exported <- if (is.null(chosen$participants)) "NA" else format(chosen$participants)
  cat(sprintf("Selection: %s (%s participants exported)%s\n\n", chosen$description, exported, narrowed))
}

FINISHED <- c("completion", "done")
# Participant means summed in different orders differ in the last bits: values this close
# are one tie, as the server ranks them.
TIE <- 1e-9

read <- function(name) read.csv(file.path(directory, name), colClasses = "character", na.strings = character(0), check.names = FALSE)
num <- function(x) suppressWarnings(as.numeric(ifelse(x == "NA", NA, x)))
nz <- function(x) if (is.null(x) || length(x) == 0 || is.na(x)) NULL else x

describe <- function(v) {
  n <- length(v)
  out <- list(n = n, mean = NULL, sd = NULL, se = NULL, median = NULL, ci_low = NULL, ci_high = NULL)
  if (n == 0) return(out)
  out$mean <- mean(v)
  out$median <- median(v)
  if (n > 1) {
    out$sd <- sd(v)
    out$se <- out$sd / sqrt(n)
    half <- out$se * qt(0.975, n - 1)
    out$ci_low <- out$mean - half
    out$ci_high <- out$mean + half
  }
  out
}

# Welch-type test of sum c_i mean_i > 0 with Satterthwaite df; one-sided p.
# Every value within TIE of the group's mean: no spread (sums in another order).
spread_free <- function(g) all(abs(g - mean(g)) <= TIE)

contrast <- function(groups, c) {
  if (length(groups) != length(c) || any(sapply(groups, length) < 2)) return(NULL)
  v <- mapply(function(g, ci) ci^2 * var(g) / length(g), groups, c)
  est <- sum(mapply(function(g, ci) ci * mean(g), groups, c))
  se2 <- sum(v)
  if (!(se2 > 0) || all(sapply(groups, spread_free))) return(NULL)
  df <- se2^2 / sum(v^2 / (sapply(groups, length) - 1))
  t <- est / sqrt(se2)
  half <- sqrt(se2) * qt(0.975, df)
  list(estimate = est, ci_low = est - half, ci_high = est + half, t = t, df = df,
       p_one_sided = min(max(pt(t, df, lower.tail = FALSE), 0), 1), p_adjusted = NULL, as_predicted = est > 0)
}

# Hedges' g (one condition against one) or the standardised contrast: the contrast over the
# pooled within-condition SD, times J = 1 - 3/(4 df - 1); 95% normal-approximation interval
# with se = J sqrt(sum c^2/n + delta^2/(2 df)) (Hedges and Olkin).
standardised_contrast <- function(groups, c) {
  if (length(groups) != length(c) || any(sapply(groups, length) < 2)) return(NULL)
  n <- sapply(groups, length)
  psi <- sum(mapply(function(g, ci) ci * mean(g), groups, c))
  df <- sum(n) - length(groups)
  sd <- sqrt(sum(sapply(groups, function(g) (length(g) - 1) * var(g))) / df)
  if (!(sd > 0)) return(NULL)
  delta <- psi / sd
  j <- 1 - 3 / (4 * df - 1)
  se <- j * sqrt(sum(c^2 / n) + delta^2 / (2 * df))
  g <- j * delta
  z <- qnorm(0.975)
  kind <- if (length(groups) == 2 && c[1] == 1 && c[2] == -1) "hedges_g" else "standardised_contrast"
  list(kind = kind, estimate = g, se = se, ci_low = g - z * se, ci_high = g + z * se, df = df)
}

snap_ties <- function(v) {
  o <- order(v)
  out <- v
  i <- 1
  while (i <= length(o)) {
    j <- i
    while (j < length(o) && abs(v[o[j + 1]] - v[o[i]]) <= TIE) j <- j + 1
    out[o[i:j]] <- v[o[i]]
    i <- j + 1
  }
  out
}

two_groups <- function(a, b) {
  na <- length(a); nb <- length(b)
  if (na < 2 || nb < 2) return(NULL)
  va <- var(a) / na; vb <- var(b) / nb
  flat <- spread_free(a) && spread_free(b)
  if (va + vb > 0 && !flat) {
    w <- t.test(a, b, var.equal = FALSE)
    t <- unname(w$statistic); df <- unname(w$parameter); p <- w$p.value
  } else {
    t <- 0; df <- na + nb - 2; p <- if (abs(mean(a) - mean(b)) <= TIE) 1 else 0
  }
  pooled <- sqrt(((na - 1) * var(a) + (nb - 1) * var(b)) / (na + nb - 2))
  d <- if (pooled > 0 && !flat) (mean(a) - mean(b)) / pooled else 0
  s <- snap_ties(c(a, b))
  if (diff(range(s)) > 0) {
    mw <- suppressWarnings(wilcox.test(s[1:na], s[(na + 1):(na + nb)], exact = FALSE, correct = TRUE))
    u <- unname(mw$statistic); mwp <- mw$p.value
  } else {
    u <- na * nb / 2; mwp <- 1
  }
  list(welch_t = t, welch_df = df, welch_p = min(max(p, 0), 1), hedges_g = d * (1 - 3 / (4 * (na + nb) - 9)),
       mann_whitney_u = u, mann_whitney_p = min(max(mwp, 0), 1), rank_biserial = 2 * u / (na * nb) - 1)
}

many_groups <- function(groups) {
  k <- length(groups)
  if (k < 2 || any(sapply(groups, length) == 0)) return(NULL)
  all <- unlist(groups); n <- length(all)
  if (n <= k) return(NULL)
  g <- factor(rep(seq_len(k), sapply(groups, length)))
  grand <- mean(all)
  ssb <- sum(sapply(groups, function(x) length(x) * (mean(x) - grand)^2))
  ssw <- sum(sapply(groups, function(x) sum((x - mean(x))^2)))
  # Spread within the tie tolerance is none, as on the server.
  if (all(sapply(groups, function(x) abs(mean(x) - grand) <= TIE))) ssb <- 0
  if (all(sapply(groups, function(x) all(abs(x - mean(x)) <= TIE)))) ssw <- 0
  if (ssw > 0) {
    f <- (ssb / (k - 1)) / (ssw / (n - k)); p <- pf(f, k - 1, n - k, lower.tail = FALSE)
  } else if (ssb > 0) { f <- Inf; p <- 0 } else { f <- 0; p <- 1 }
  s <- snap_ties(all)
  if (diff(range(s)) > 0) {
    kw <- kruskal.test(s, g); h <- unname(kw$statistic); kp <- kw$p.value
  } else { h <- 0; kp <- 1 }
  list(anova_f = f, anova_df_between = k - 1, anova_df_within = n - k, anova_p = min(max(p, 0), 1),
       eta_squared = if (ssb + ssw > 0) ssb / (ssb + ssw) else 0, kruskal_h = h, kruskal_df = k - 1,
       kruskal_p = min(max(kp, 0), 1), epsilon_squared = h / (n - 1))
}

people <- read("participants.csv")
rounds <- read("rounds.csv")
survey <- read("survey.csv")
keep <- people$excluded == "FALSE" & people$stage %in% FINISHED
if (simulated == "exclude") keep <- keep & people$simulated == "FALSE"
if (simulated == "only") keep <- keep & people$simulated == "TRUE"
completers <- people[keep, ]
codes <- completers$participant
# The practice game is in rounds.csv too, flagged; the analysis is of the round games.
rounds <- rounds[rounds$participant %in% codes & rounds$practice == "FALSE", ]
rounds$ratio <- num(rounds$performance_ratio)
rounds$position <- num(rounds$round) + 1
# The study's conditions in its order, and in the models' level order (the first is the
# reference: a condition without demonstrations when there is one), as the server has them.
conditions <- Filter(function(c) any(rounds$condition == c), unlist(package$analysis$conditions))
model_levels <- Filter(function(c) c %in% conditions, unlist(package$analysis$model_conditions))

ratio <- tapply(rounds$ratio, rounds$participant, function(x) if (all(is.na(x))) NA else mean(x, na.rm = TRUE))
answered <- rounds[rounds$strategy_correct != "NA", ]
accuracy <- tapply(answered$strategy_correct == "TRUE", answered$participant, mean)
survey <- survey[survey$participant %in% codes, ]
survey$scored <- num(survey$scored)
scales <- unique(survey$scale)
per <- data.frame(participant = codes, condition = completers$condition, stringsAsFactors = FALSE)
per$ratio <- unname(ratio[per$participant])
per$accuracy <- unname(accuracy[per$participant])
for (s in scales) {
  m <- tapply(survey$scored[survey$scale == s], survey$participant[survey$scale == s], mean)
  per[[s]] <- unname(m[per$participant])
}
values <- function(conds, column) {
  if (!(column %in% names(per))) return(numeric(0))
  v <- per[[column]][per$condition %in% conds]
  v[!is.na(v)]
}

result <- list(n = nrow(per), conditions = lapply(conditions, function(c) {
  list(condition = c, performance_ratio = describe(values(c, "ratio")), strategy_accuracy = describe(values(c, "accuracy")),
       scales = setNames(lapply(scales, function(s) describe(values(c, s))), scales))
}))
# The study's declared hypotheses and analysis plan, from datapackage.json.
plan <- package$analysis
measure_values <- function(measure) {
  if (measure$kind == "performance_ratio") return(per$ratio)
  if (measure$kind == "strategy_accuracy") return(per$accuracy)
  scales <- unlist(measure$scales)
  if (!all(scales %in% names(per))) return(rep(NA_real_, nrow(per)))
  rowMeans(as.matrix(per[, scales, drop = FALSE]))
}
group_text <- function(g) if (length(g) == 1) g[[1]] else sprintf("mean(%s)", paste(g, collapse = ", "))
# Each comparison a one-sided contrast of equally weighted condition means; with several
# (than_each) an intersection-union test, the hypothesis's p the largest.
test_hypothesis <- function(h) {
  column <- measure_values(h$measure)
  of <- function(cond) { v <- column[per$condition == cond]; v[!is.na(v)] }
  better <- unlist(h$better)
  names <- better
  for (g in h$than) names <- c(names, setdiff(unlist(g), names))
  data <- setNames(lapply(names, of), names)
  comparisons <- lapply(h$than, function(g) {
    g <- unlist(g)
    conds <- c(better, g)
    w <- c(rep(1 / length(better), length(better)), rep(-1 / length(g), length(g)))
    gs <- unname(data[conds])
    list(test = sprintf("%s > %s", group_text(better), group_text(g)), weights = mapply(function(cn, wi) list(cn, wi), conds, w, SIMPLIFY = FALSE, USE.NAMES = FALSE),
         contrast = contrast(gs, w), effect = standardised_contrast(gs, w),
         two_groups = two_groups(unlist(data[better], use.names = FALSE), unlist(data[g], use.names = FALSE)))
  })
  tests <- lapply(comparisons, function(x) x$contrast)
  primary <- NULL
  if (length(tests) > 0 && all(!sapply(tests, is.null))) primary <- tests[[which.max(sapply(tests, function(t) t$p_one_sided))]]
  groups <- unname(data)
  list(id = h$id, groups = lapply(groups, describe), comparisons = comparisons, primary = primary,
       many_groups = if (length(groups) >= 3) many_groups(groups) else NULL, supported = FALSE)
}
hypotheses <- lapply(plan$hypotheses, test_hypothesis)
tested <- which(!sapply(hypotheses, function(h) is.null(h$primary)))
if (length(tested) > 0) {
  p <- sapply(hypotheses[tested], function(h) h$primary$p_one_sided)
  adjusted <- if (plan$correction == "none") p else p.adjust(p, method = plan$correction)
  for (i in seq_along(tested)) {
    hypotheses[[tested[i]]]$primary$p_adjusted <- adjusted[i]
    hypotheses[[tested[i]]]$supported <- hypotheses[[tested[i]]]$primary$as_predicted && adjusted[i] < plan$alpha
  }
}
result$hypotheses <- hypotheses

# References as on the server: the first of the models' condition order, the
# configuration first in byte order of its name, the first position.
d <- rounds[!is.na(rounds$ratio), ]
present <- model_levels[model_levels %in% d$condition]
d$condition <- factor(d$condition, levels = present)
d$configuration <- factor(d$configuration, levels = sort(unique(d$configuration), method = "radix"))
d$position <- factor(d$position, levels = sort(unique(d$position)))
fit <- lmerTest::lmer(ratio ~ condition + configuration + position + (1 | participant), data = d, REML = TRUE)
# Satterthwaite's degrees of freedom (lmerTest); on the boundary (no participant variance)
# the server reports none.
coefs <- summary(fit, ddf = "Satterthwaite")$coefficients
est <- fixef(fit)
se <- sqrt(diag(as.matrix(vcov(fit))))
vc <- as.data.frame(VarCorr(fit))
tau2 <- vc$vcov[vc$grp == "participant"]
sigma2 <- vc$vcov[vc$grp == "Residual"]
z975 <- qnorm(0.975)
result$model <- list(n_observations = nrow(d), n_groups = length(unique(d$participant)),
  fixed = lapply(seq_along(est), function(i) list(term = names(est)[i], estimate = unname(est[i]), se = unname(se[i]),
    z = unname(est[i] / se[i]), p = 2 * pnorm(-abs(unname(est[i] / se[i]))),
    ci_low = unname(est[i] - z975 * se[i]), ci_high = unname(est[i] + z975 * se[i]),
    df = if (tau2 > 0) unname(coefs[i, "df"]) else NULL, p_satterthwaite = if (tau2 > 0) unname(coefs[i, "Pr(>|t|)"]) else NULL)),
  tau2 = tau2, sigma2 = sigma2, icc = tau2 / (tau2 + sigma2))

result$selection <- c(chosen, list(simulated_analysed = simulated))

# A round at or above this ratio is at the ceiling (the optimum, up to the last bits).
CEILING <- 1 - 1e-9

fixed_effects <- function(fit, tau2) {
  coefs <- summary(fit, ddf = "Satterthwaite")$coefficients
  est <- fixef(fit)
  se <- sqrt(diag(as.matrix(vcov(fit))))
  z975 <- qnorm(0.975)
  lapply(seq_along(est), function(i) list(term = names(est)[i], estimate = unname(est[i]), se = unname(se[i]),
    z = unname(est[i] / se[i]), p = 2 * pnorm(-abs(unname(est[i] / se[i]))),
    ci_low = unname(est[i] - z975 * se[i]), ci_high = unname(est[i] + z975 * se[i]),
    df = if (tau2 > 0) unname(coefs[i, "df"]) else NULL, p_satterthwaite = if (tau2 > 0) unname(coefs[i, "Pr(>|t|)"]) else NULL))
}

# The secondary model with the condition x configuration interaction (REML; lme4 drops the
# columns of cells without rounds, as the server does), and the likelihood-ratio test
# against the primary model: lme4's anova refits both by ML.
interaction_test <- function(d, primary) {
  fit1 <- tryCatch(suppressMessages(lmerTest::lmer(ratio ~ condition * configuration + position + (1 | participant), data = d, REML = TRUE)),
                   error = function(e) NULL)
  if (is.null(fit1)) return(NULL)
  a <- suppressMessages(anova(primary, fit1))
  vc <- as.data.frame(VarCorr(fit1))
  tau2 <- vc$vcov[vc$grp == "participant"]
  sigma2 <- vc$vcov[vc$grp == "Residual"]
  ml <- suppressMessages(update(fit1, REML = FALSE))
  ml_vc <- as.data.frame(VarCorr(ml))
  list(model = list(n_observations = nrow(d), n_groups = length(unique(d$participant)), fixed = fixed_effects(fit1, tau2),
                    tau2 = tau2, sigma2 = sigma2, icc = tau2 / (tau2 + sigma2), ml_deviance = a$deviance[2],
                    ml_tau2 = ml_vc$vcov[ml_vc$grp == "participant"]),
       likelihood_ratio = list(chi2 = a$Chisq[2], df = a$Df[2], p = a[["Pr(>Chisq)"]][2]),
       primary_ml_deviance = a$deviance[1])
}

# Cronbach's alpha per scale over the participants who answered all its items (attention
# items in no scale), with Feldt's 95% interval.
reliability <- function(survey) {
  items <- survey[survey$attention != "TRUE" & survey$scale != "NA", ]
  lapply(unique(items$scale), function(scale) {
    names <- unique(items$item[items$scale == scale])
    here <- items[items$item %in% names, ]
    wide <- tapply(here$scored, list(here$participant, here$item), function(x) x[1])
    rows <- wide[stats::complete.cases(wide), names, drop = FALSE]
    k <- length(names); n <- nrow(rows)
    alpha <- NULL
    if (k >= 2 && n >= 3) {
      total <- var(rowSums(rows))
      if (total > 0) {
        a <- k / (k - 1) * (1 - sum(apply(rows, 2, var)) / total)
        df1 <- n - 1; df2 <- (n - 1) * (k - 1)
        alpha <- list(alpha = a, ci_low = 1 - (1 - a) * qf(0.975, df1, df2), ci_high = 1 - (1 - a) * qf(0.025, df1, df2))
      }
    }
    list(scale = scale, items = k, n = n, alpha = alpha)
  })
}

# Per condition: the completers' rounds with a ratio and the share of them at the ceiling.
ceiling_shares <- function(rounds, conditions) {
  lapply(conditions, function(c) {
    r <- rounds$ratio[rounds$condition == c & !is.na(rounds$ratio)]
    list(condition = c, rounds = length(r), ceiling_share = if (length(r) > 0) mean(r >= CEILING) else NULL)
  })
}

interaction <- interaction_test(d, fit)
if (!is.null(interaction)) {
  result$model$ml_deviance <- interaction$primary_ml_deviance
  ml_vc <- as.data.frame(VarCorr(suppressMessages(update(fit, REML = FALSE))))
  result$model$ml_tau2 <- ml_vc$vcov[ml_vc$grp == "participant"]
  interaction$primary_ml_deviance <- NULL
}
result$interaction <- interaction
result$reliability <- reliability(survey)
result$ceiling <- ceiling_shares(rounds, conditions)

if (as_json) {
  cat(jsonlite::toJSON(result, auto_unbox = TRUE, null = "null", digits = NA), "\n")
} else {
  f <- function(x) if (is.null(x)) "NA" else sprintf("%.3f", x)
  cat(sprintf("Completers: n = %d\n\n", result$n))
  for (c in result$conditions) {
    p <- c$performance_ratio
    cat(sprintf("%-12s n = %3d  mean %s [%s, %s]\n", c$condition, p$n, f(p$mean), f(p$ci_low), f(p$ci_high)))
  }
  for (h in result$hypotheses) {
    p <- h$primary
    if (is.null(p)) { cat(sprintf("%s: not enough data\n", h$id)); next }
    verdict <- if (!p$as_predicted) "opposite to the prediction" else if (h$supported) "supported" else "not significant"
    for (c in h$comparisons) {
      t <- c$contrast
      cat(sprintf("  %s: estimate %.3f [%.3f, %.3f], t(%.1f) = %.3f, one-sided p = %.4f\n", c$test, t$estimate, t$ci_low, t$ci_high, t$df, t$t, t$p_one_sided))
    }
    cat(sprintf("%s: one-sided p = %.4f, adjusted p = %.4f: %s\n", h$id, p$p_one_sided, p$p_adjusted, verdict))
  }
  cat(sprintf("\nMixed model (REML), %d rounds of %d participants, ICC = %.3f\n", result$model$n_observations, result$model$n_groups, result$model$icc))
  print(summary(fit)$coefficients)
  if (!is.null(result$interaction)) {
    lr <- result$interaction$likelihood_ratio
    cat(sprintf("Condition x configuration: likelihood-ratio chi2(%d) = %.3f, p = %.4f\n", as.integer(lr$df), lr$chi2, lr$p))
  }
  for (r in result$reliability) {
    a <- r$alpha
    cat(sprintf("Cronbach's alpha, %s (%d items, n = %d): %s\n", r$scale, r$items, r$n,
                if (is.null(a)) "NA" else sprintf("%.3f [%.3f, %.3f]", a$alpha, a$ci_low, a$ci_high)))
  }
  for (c in result$ceiling) cat(sprintf("Rounds at the ceiling, %s: %s of %d\n", c$condition, f(c$ceiling_share), c$rounds))
}

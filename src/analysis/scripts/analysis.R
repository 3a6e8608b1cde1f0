#!/usr/bin/env Rscript
# The analysis of a coteach study, from its exported CSV files.
#
# Prints what the server's analysis page shows: the descriptive table by condition with 95%
# intervals, H1-H3 one-sided in the paper's direction with Holm's adjustment, the robustness
# checks (Welch, Mann-Whitney U, ANOVA, Kruskal-Wallis) and the primary linear mixed model
#     performance_ratio ~ condition + configuration + position + (1 | participant)
# fitted by REML with lme4. The unit of H1-H3 is the participant; only completers
# (participants who finished every round and the questionnaire, stage `completion` or
# `done`) and no excluded participant count, as on the server.
#
#     Rscript analysis.R EXPORT_DIR [--simulated exclude|include|only] [--json]
#
# Needs lme4 (and jsonlite for --json): install.packages(c("lme4", "jsonlite")), or on
# Debian apt-get install r-cran-lme4 r-cran-jsonlite.

suppressPackageStartupMessages(library(lme4))

args <- commandArgs(trailingOnly = TRUE)
if (length(args) < 1) stop("usage: Rscript analysis.R EXPORT_DIR [--simulated exclude|include|only] [--json]")
directory <- args[1]
simulated <- "exclude"
if ("--simulated" %in% args) simulated <- args[which(args == "--simulated") + 1]
as_json <- "--json" %in% args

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
contrast <- function(groups, c) {
  if (length(groups) != length(c) || any(sapply(groups, length) < 2)) return(NULL)
  v <- mapply(function(g, ci) ci^2 * var(g) / length(g), groups, c)
  est <- sum(mapply(function(g, ci) ci * mean(g), groups, c))
  se2 <- sum(v)
  if (!(se2 > 0)) return(NULL)
  df <- se2^2 / sum(v^2 / (sapply(groups, length) - 1))
  t <- est / sqrt(se2)
  half <- sqrt(se2) * qt(0.975, df)
  list(estimate = est, ci_low = est - half, ci_high = est + half, t = t, df = df,
       p_one_sided = min(max(pt(t, df, lower.tail = FALSE), 0), 1), p_holm = NULL, as_predicted = est > 0)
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
  if (va + vb > 0) {
    w <- t.test(a, b, var.equal = FALSE)
    t <- unname(w$statistic); df <- unname(w$parameter); p <- w$p.value
  } else {
    t <- 0; df <- na + nb - 2; p <- if (mean(a) == mean(b)) 1 else 0
  }
  pooled <- sqrt(((na - 1) * var(a) + (nb - 1) * var(b)) / (na + nb - 2))
  d <- if (pooled > 0) (mean(a) - mean(b)) / pooled else 0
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
complexity <- tapply(num(rounds$complexity), rounds$condition, function(x) x[1])
demos <- names(complexity)[!is.na(complexity)]
demos <- demos[order(complexity[demos], demos, method = "radix")]
conditions <- c(demos, names(complexity)[is.na(complexity)])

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
demo_vs_explicit <- function(id, column) {
  a <- values(demos, column); b <- values("explicit", column)
  list(id = id, groups = list(describe(a), describe(b)), primary = contrast(list(a, b), c(1, -1)),
       two_groups = two_groups(a, b), many_groups = NULL)
}
h2_groups <- lapply(demos, function(c) values(c, "ratio"))
weights <- if (length(demos) >= 2) c(1, rep(-1 / (length(demos) - 1), length(demos) - 1)) else numeric(0)
h2 <- list(id = "H2", groups = lapply(h2_groups, describe), primary = if (length(demos) >= 2) contrast(h2_groups, weights) else NULL,
           two_groups = NULL, many_groups = many_groups(h2_groups))
hypotheses <- list(demo_vs_explicit("H1", "ratio"), h2, demo_vs_explicit("H3", "learning"))
tested <- which(!sapply(hypotheses, function(h) is.null(h$primary)))
if (length(tested) > 0) {
  adjusted <- p.adjust(sapply(hypotheses[tested], function(h) h$primary$p_one_sided), method = "holm")
  for (i in seq_along(tested)) hypotheses[[tested[i]]]$primary$p_holm <- adjusted[i]
}
result$hypotheses <- hypotheses

# References as on the server: explicit (then the conditions by complexity), the
# configuration first in byte order of its name, the first position.
d <- rounds[!is.na(rounds$ratio), ]
present <- conditions[conditions %in% d$condition]
d$condition <- factor(d$condition, levels = c(present[present == "explicit"], present[present != "explicit"]))
d$configuration <- factor(d$configuration, levels = sort(unique(d$configuration), method = "radix"))
d$position <- factor(d$position, levels = sort(unique(d$position)))
fit <- lmer(ratio ~ condition + configuration + position + (1 | participant), data = d, REML = TRUE)
est <- fixef(fit)
se <- sqrt(diag(as.matrix(vcov(fit))))
vc <- as.data.frame(VarCorr(fit))
tau2 <- vc$vcov[vc$grp == "participant"]
sigma2 <- vc$vcov[vc$grp == "Residual"]
z975 <- qnorm(0.975)
result$model <- list(n_observations = nrow(d), n_groups = length(unique(d$participant)),
  fixed = lapply(seq_along(est), function(i) list(term = names(est)[i], estimate = unname(est[i]), se = unname(se[i]),
    z = unname(est[i] / se[i]), p = 2 * pnorm(-abs(unname(est[i] / se[i]))),
    ci_low = unname(est[i] - z975 * se[i]), ci_high = unname(est[i] + z975 * se[i]))),
  tau2 = tau2, sigma2 = sigma2, icc = tau2 / (tau2 + sigma2))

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
    verdict <- if (!p$as_predicted) "opposite to the prediction" else if (p$p_holm < 0.05) "supported" else "not significant"
    cat(sprintf("%s: estimate %.3f [%.3f, %.3f], t(%.1f) = %.3f, one-sided p = %.4f, Holm p = %.4f: %s\n",
                h$id, p$estimate, p$ci_low, p$ci_high, p$df, p$t, p$p_one_sided, p$p_holm, verdict))
  }
  cat(sprintf("\nMixed model (REML), %d rounds of %d participants, ICC = %.3f\n", result$model$n_observations, result$model$n_groups, result$model$icc))
  print(summary(fit)$coefficients)
}

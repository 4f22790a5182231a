-- Macros for analysts. Rates come with a 95% Wilson score interval (z = 1.959964, z^2 / 2 and z^2 / 4
-- spelled out below), which stays inside [0, 1] and is honest for small groups.

CREATE OR REPLACE MACRO wilson_low(k, n) AS
    CASE WHEN n = 0 THEN NULL ELSE greatest(0.0,
        ((k + 1.920729410347062) / n
         - 1.959963984540054 * sqrt((k::DOUBLE * (n - k) / n + 0.960364705173531) / (n * n)))
        / (1 + 3.841458820694124 / n))
    END;

CREATE OR REPLACE MACRO wilson_high(k, n) AS
    CASE WHEN n = 0 THEN NULL ELSE least(1.0,
        ((k + 1.920729410347062) / n
         + 1.959963984540054 * sqrt((k::DOUBLE * (n - k) / n + 0.960364705173531) / (n * n)))
        / (1 + 3.841458820694124 / n))
    END;

-- Failure rate per semantic class of the target (from the expert features; 'unknown' without them).
CREATE OR REPLACE MACRO failure_rate_by_class() AS TABLE
SELECT
    target_class,
    n_picks,
    n_failures,
    n_failures / n_picks AS failure_rate,
    wilson_low(n_failures, n_picks) AS failure_rate_low,
    wilson_high(n_failures, n_picks) AS failure_rate_high
FROM (
    SELECT
        coalesce(target_class, 'unknown') AS target_class,
        count(*) AS n_picks,
        count(*) FILTER (WHERE NOT label) AS n_failures
    FROM pick_features
    GROUP BY 1
)
ORDER BY failure_rate DESC, n_picks DESC;

-- Failure rate per cell and day.
CREATE OR REPLACE MACRO failure_rate_by_day() AS TABLE
SELECT
    cell_id,
    date,
    n_picks,
    n_failures,
    n_failures / n_picks AS failure_rate,
    wilson_low(n_failures, n_picks) AS failure_rate_low,
    wilson_high(n_failures, n_picks) AS failure_rate_high
FROM (
    SELECT cell_id, date, count(*) AS n_picks, count(*) FILTER (WHERE NOT label) AS n_failures
    FROM picks
    GROUP BY 1, 2
)
ORDER BY cell_id, date;

-- Share of each outcome code per semantic class of the target.
CREATE OR REPLACE MACRO outcome_mix_by_class() AS TABLE
SELECT
    target_class,
    outcome_code,
    n_picks,
    n_picks / sum(n_picks) OVER (PARTITION BY target_class) AS share
FROM (
    SELECT coalesce(target_class, 'unknown') AS target_class, outcome_code, count(*) AS n_picks
    FROM pick_features
    GROUP BY 1, 2
)
ORDER BY target_class, n_picks DESC;

-- Failure rate by the number of cups wholly on the target (an expert cue of seal quality).
CREATE OR REPLACE MACRO failure_rate_by_cups_on_target() AS TABLE
SELECT
    cups_on_target,
    n_picks,
    n_failures,
    n_failures / n_picks AS failure_rate,
    wilson_low(n_failures, n_picks) AS failure_rate_low,
    wilson_high(n_failures, n_picks) AS failure_rate_high
FROM (
    SELECT cups_on_target, count(*) AS n_picks, count(*) FILTER (WHERE NOT label) AS n_failures
    FROM pick_features
    WHERE cups_on_target IS NOT NULL AND NOT isnan(cups_on_target)
    GROUP BY 1
)
ORDER BY cups_on_target;

-- Exact ROC AUC with midranks (ties count one half), of table or view `tbl` (a name, as text), label
-- column `label` (true = success) and score column `score` (names as text). Rows with a NULL label or a
-- NULL or NaN score are left out. Counts are summed as integers and divided once, so the result equals
-- pickeval.evaluate.roc_auc_score. Example: FROM roc_auc('pick_features', 'label', 'picker_score').
CREATE OR REPLACE MACRO roc_auc(tbl, label, score) AS TABLE
WITH scored AS (
    SELECT COLUMNS(lambda c: c = label)::BOOLEAN AS y, COLUMNS(lambda c: c = score)::DOUBLE AS s
    FROM query_table(tbl)
),
per_score AS (
    SELECT s, count(*) FILTER (WHERE y) AS pos, count(*) FILTER (WHERE NOT y) AS neg
    FROM scored
    WHERE y IS NOT NULL AND s IS NOT NULL AND NOT isnan(s)
    GROUP BY s
),
ranked AS (
    SELECT pos, neg,
        coalesce(sum(neg) OVER (ORDER BY s ROWS BETWEEN UNBOUNDED PRECEDING AND 1 PRECEDING), 0) AS neg_below
    FROM per_score
)
SELECT
    CASE WHEN sum(pos) = 0 OR sum(neg) = 0 THEN NULL
         ELSE sum(pos::HUGEINT * (2 * neg_below + neg))::DOUBLE / (2.0 * sum(pos)::DOUBLE * sum(neg)::DOUBLE)
    END AS auc,
    (sum(pos) + sum(neg))::BIGINT AS n,
    sum(pos)::BIGINT AS n_success,
    sum(neg)::BIGINT AS n_failure
FROM ranked;

-- The same AUC per value of column `slice_column` (a name, as text); groups without successes or failures get NULL.
-- Example: FROM auc_by('pick_predictions', 'label', 'score', 'model_id').
CREATE OR REPLACE MACRO auc_by(tbl, label, score, slice_column) AS TABLE
WITH scored AS (
    SELECT
        COLUMNS(lambda c: c = slice_column)::VARCHAR AS slice,
        COLUMNS(lambda c: c = label)::BOOLEAN AS y,
        COLUMNS(lambda c: c = score)::DOUBLE AS s
    FROM query_table(tbl)
),
per_score AS (
    SELECT slice, s, count(*) FILTER (WHERE y) AS pos, count(*) FILTER (WHERE NOT y) AS neg
    FROM scored
    WHERE y IS NOT NULL AND s IS NOT NULL AND NOT isnan(s)
    GROUP BY slice, s
),
ranked AS (
    SELECT slice, pos, neg,
        coalesce(sum(neg) OVER (
            PARTITION BY slice ORDER BY s ROWS BETWEEN UNBOUNDED PRECEDING AND 1 PRECEDING), 0) AS neg_below
    FROM per_score
)
SELECT
    slice,
    CASE WHEN sum(pos) = 0 OR sum(neg) = 0 THEN NULL
         ELSE sum(pos::HUGEINT * (2 * neg_below + neg))::DOUBLE / (2.0 * sum(pos)::DOUBLE * sum(neg)::DOUBLE)
    END AS auc,
    (sum(pos) + sum(neg))::BIGINT AS n,
    sum(pos)::BIGINT AS n_success,
    sum(neg)::BIGINT AS n_failure
FROM ranked
GROUP BY slice
ORDER BY slice;

-- Picks of a split's role, or every pick when split_name is NULL (used by the macros below).
CREATE OR REPLACE MACRO split_picks(split_name, split_role) AS TABLE
SELECT pick_id FROM picks WHERE split_name IS NULL
UNION ALL
SELECT pick_id FROM splits WHERE split = split_name AND role = split_role;

-- Failure rates among the picks a model accepts, by acceptance rate 5 %, 10 %, ..., 100 %: at rate r the
-- model accepts the picks scoring at or above its ceil(r * n)-th highest score (ties accepted together,
-- as pickeval.evaluate does). Example: FROM acceptance_curve('picker', split_name := 'default').
CREATE OR REPLACE MACRO acceptance_curve(model, split_name := NULL, split_role := 'test') AS TABLE
WITH scored AS (
    SELECT score, outcome_code
    FROM pick_predictions
    WHERE model_id = model AND pick_id IN (FROM split_picks(split_name, split_role))
),
per_score AS (
    SELECT score,
        count(*) AS n_s,
        count(*) FILTER (WHERE outcome_code <> 'success') AS failures_s,
        count(*) FILTER (WHERE outcome_code = 'no_pick') AS no_pick_s,
        count(*) FILTER (WHERE outcome_code = 'drop_in_tote') AS drop_in_tote_s,
        count(*) FILTER (WHERE outcome_code = 'amnesty') AS amnesty_s,
        count(*) FILTER (WHERE outcome_code = 'multipick') AS multipick_s,
        count(*) FILTER (WHERE outcome_code = 'mispick') AS mispick_s,
        count(*) FILTER (WHERE outcome_code = 'damage') AS damage_s
    FROM scored
    GROUP BY score
),
cumulative AS (
    SELECT score,
        sum(n_s) OVER w AS accepted,
        sum(failures_s) OVER w AS failures,
        sum(no_pick_s) OVER w AS no_pick,
        sum(drop_in_tote_s) OVER w AS drop_in_tote,
        sum(amnesty_s) OVER w AS amnesty,
        sum(multipick_s) OVER w AS multipick,
        sum(mispick_s) OVER w AS mispick,
        sum(damage_s) OVER w AS damage,
        sum(n_s) OVER () AS n
    FROM per_score
    WINDOW w AS (ORDER BY score DESC ROWS BETWEEN UNBOUNDED PRECEDING AND CURRENT ROW)
),
grid AS (SELECT round(g * 0.05, 2)::DOUBLE AS acceptance FROM range(1, 21) AS t(g)),
points AS (
    SELECT g.acceptance, c.*
    FROM grid AS g
    JOIN cumulative AS c ON c.accepted >= ceil(g.acceptance * c.n - 1e-9)
    QUALIFY row_number() OVER (PARTITION BY g.acceptance ORDER BY c.accepted) = 1
)
SELECT
    acceptance,
    score AS threshold,
    accepted / n AS realised_acceptance,
    accepted::BIGINT AS n_accepted,
    failures::BIGINT AS n_failures,
    failures / accepted AS failure_rate,
    wilson_low(failures, accepted) AS failure_rate_low,
    wilson_high(failures, accepted) AS failure_rate_high,
    no_pick / accepted AS no_pick_rate,
    drop_in_tote / accepted AS drop_in_tote_rate,
    amnesty / accepted AS amnesty_rate,
    multipick / accepted AS multipick_rate,
    mispick / accepted AS mispick_rate,
    damage / accepted AS damage_rate
FROM points
ORDER BY acceptance;

-- Which failures a model avoids against a baseline at one acceptance rate (a share, e.g. 0.8), on the
-- picks both scored: per failure code, the rate among each one's accepted picks and the relative change
-- model / baseline - 1 (NULL where the baseline has none). The point estimates of
-- pickeval.evaluate.failure_breakdown. Example: FROM failure_breakdown('<model_id>', 'picker', 0.8).
CREATE OR REPLACE MACRO failure_breakdown(model, baseline, rate, split_name := NULL, split_role := 'test') AS TABLE
WITH both_scored AS (
    SELECT m.pick_id, m.outcome_code, m.score AS model_score, b.score AS baseline_score
    FROM pick_predictions AS m
    JOIN pick_predictions AS b USING (pick_id)
    WHERE m.model_id = model AND b.model_id = baseline
      AND m.pick_id IN (FROM split_picks(split_name, split_role))
),
ranked AS (
    SELECT *,
        row_number() OVER (ORDER BY model_score DESC) AS model_k,
        row_number() OVER (ORDER BY baseline_score DESC) AS baseline_k,
        ceil(rate * count(*) OVER () - 1e-9) AS need
    FROM both_scored
),
thresholds AS (
    SELECT
        coalesce(max(model_score) FILTER (WHERE model_k = need), 'inf'::DOUBLE) AS model_t,
        coalesce(max(baseline_score) FILTER (WHERE baseline_k = need), 'inf'::DOUBLE) AS baseline_t
    FROM ranked
),
accepted AS (
    SELECT
        count(*) FILTER (WHERE model_score >= model_t) AS model_accepted,
        count(*) FILTER (WHERE baseline_score >= baseline_t) AS baseline_accepted
    FROM both_scored, thresholds
),
counts AS (
    SELECT outcome_code,
        count(*) FILTER (WHERE model_score >= model_t) AS model_failures,
        count(*) FILTER (WHERE baseline_score >= baseline_t) AS baseline_failures
    FROM both_scored, thresholds
    GROUP BY outcome_code
),
codes AS (
    SELECT * FROM (VALUES (1, 'no_pick'), (2, 'drop_in_tote'), (3, 'amnesty'), (4, 'multipick'),
                          (5, 'mispick'), (6, 'damage')) AS t(outcome, outcome_code)
)
SELECT
    c.outcome_code,
    coalesce(k.model_failures, 0)::BIGINT AS model_failures,
    a.model_accepted::BIGINT AS model_accepted,
    coalesce(k.model_failures, 0) / nullif(a.model_accepted, 0) AS model_rate,
    coalesce(k.baseline_failures, 0)::BIGINT AS baseline_failures,
    a.baseline_accepted::BIGINT AS baseline_accepted,
    coalesce(k.baseline_failures, 0) / nullif(a.baseline_accepted, 0) AS baseline_rate,
    (coalesce(k.model_failures, 0) / nullif(a.model_accepted, 0))
        / nullif(coalesce(k.baseline_failures, 0) / nullif(a.baseline_accepted, 0), 0) - 1 AS relative_change
FROM codes AS c
LEFT JOIN counts AS k USING (outcome_code)
CROSS JOIN accepted AS a
ORDER BY c.outcome;

-- Macros for analysts. Rates come with a 95% Wilson score interval (z = 1.959964, z^2 / 2 and z^2 / 4
-- spelled out below), which stays inside [0, 1] and is honest for small groups.
--
-- A macro's body is pasted into the caller's query, so a name inside it can capture the caller's: with
-- an inner alias `m`, `LATERAL failure_breakdown(m.model_id, ...)` would read the macro's own `m`.
-- Hence every alias and CTE inside starts with `__pe_`, and a macro that takes values binds them first
-- in the FROM-less CTE `__pe_args` (read once: DuckDB cannot read a correlated CTE twice), where an
-- argument can only mean the caller's columns, qualified or not.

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
-- pickeval.metrics.roc_auc_score. Example: FROM roc_auc('pick_features', 'label', 'picker_score').
-- (The three arguments must be text constants: DuckDB reads them before the query runs.)
CREATE OR REPLACE MACRO roc_auc(tbl, label, score) AS TABLE
WITH __pe_scored AS (
    SELECT COLUMNS(lambda __pe_c: __pe_c = label)::BOOLEAN AS __pe_y,
        COLUMNS(lambda __pe_c: __pe_c = score)::DOUBLE AS __pe_s
    FROM query_table(tbl)
),
__pe_per_score AS (
    SELECT __pe_s, count(*) FILTER (WHERE __pe_y) AS __pe_pos, count(*) FILTER (WHERE NOT __pe_y) AS __pe_neg
    FROM __pe_scored
    WHERE __pe_y IS NOT NULL AND __pe_s IS NOT NULL AND NOT isnan(__pe_s)
    GROUP BY __pe_s
),
__pe_ranked AS (
    SELECT __pe_pos, __pe_neg,
        coalesce(sum(__pe_neg) OVER (ORDER BY __pe_s ROWS BETWEEN UNBOUNDED PRECEDING AND 1 PRECEDING), 0)
            AS __pe_neg_below
    FROM __pe_per_score
)
SELECT
    CASE WHEN sum(__pe_pos) = 0 OR sum(__pe_neg) = 0 THEN NULL
         ELSE sum(__pe_pos::HUGEINT * (2 * __pe_neg_below + __pe_neg))::DOUBLE
              / (2.0 * sum(__pe_pos)::DOUBLE * sum(__pe_neg)::DOUBLE)
    END AS auc,
    (sum(__pe_pos) + sum(__pe_neg))::BIGINT AS n,
    sum(__pe_pos)::BIGINT AS n_success,
    sum(__pe_neg)::BIGINT AS n_failure
FROM __pe_ranked;

-- The same AUC per value of column `slice_column` (a name, as text); groups without successes or failures get NULL.
-- Example: FROM auc_by('pick_predictions', 'label', 'score', 'model_id').
CREATE OR REPLACE MACRO auc_by(tbl, label, score, slice_column) AS TABLE
WITH __pe_scored AS (
    SELECT
        COLUMNS(lambda __pe_c: __pe_c = slice_column)::VARCHAR AS __pe_slice,
        COLUMNS(lambda __pe_c: __pe_c = label)::BOOLEAN AS __pe_y,
        COLUMNS(lambda __pe_c: __pe_c = score)::DOUBLE AS __pe_s
    FROM query_table(tbl)
),
__pe_per_score AS (
    SELECT __pe_slice, __pe_s,
        count(*) FILTER (WHERE __pe_y) AS __pe_pos, count(*) FILTER (WHERE NOT __pe_y) AS __pe_neg
    FROM __pe_scored
    WHERE __pe_y IS NOT NULL AND __pe_s IS NOT NULL AND NOT isnan(__pe_s)
    GROUP BY __pe_slice, __pe_s
),
__pe_ranked AS (
    SELECT __pe_slice, __pe_pos, __pe_neg,
        coalesce(sum(__pe_neg) OVER (PARTITION BY __pe_slice ORDER BY __pe_s
            ROWS BETWEEN UNBOUNDED PRECEDING AND 1 PRECEDING), 0) AS __pe_neg_below
    FROM __pe_per_score
)
SELECT
    __pe_slice AS slice,
    CASE WHEN sum(__pe_pos) = 0 OR sum(__pe_neg) = 0 THEN NULL
         ELSE sum(__pe_pos::HUGEINT * (2 * __pe_neg_below + __pe_neg))::DOUBLE
              / (2.0 * sum(__pe_pos)::DOUBLE * sum(__pe_neg)::DOUBLE)
    END AS auc,
    (sum(__pe_pos) + sum(__pe_neg))::BIGINT AS n,
    sum(__pe_pos)::BIGINT AS n_success,
    sum(__pe_neg)::BIGINT AS n_failure
FROM __pe_ranked
GROUP BY __pe_slice
ORDER BY __pe_slice;

-- Picks of a split's role, or every pick when split_name is NULL.
-- Example: FROM split_picks(current_split(), 'test').
CREATE OR REPLACE MACRO split_picks(split_name, split_role) AS TABLE
WITH __pe_args AS (SELECT split_name::VARCHAR AS __pe_split, split_role::VARCHAR AS __pe_role)
SELECT __pe_p.pick_id
FROM __pe_args
CROSS JOIN picks AS __pe_p
LEFT JOIN splits AS __pe_s
    ON __pe_s.pick_id = __pe_p.pick_id AND __pe_s.split = __pe_args.__pe_split
    AND __pe_s.role = __pe_args.__pe_role
WHERE __pe_args.__pe_split IS NULL OR __pe_s.pick_id IS NOT NULL;

-- Failure rates among the picks a model accepts, by acceptance rate 5 %, 10 %, ..., 100 %: at rate r the
-- model accepts the picks scoring at or above its ceil(r * n)-th highest score (ties accepted together,
-- as pickeval.metrics does). Example: FROM acceptance_curve('picker', split_name := current_split()).
CREATE OR REPLACE MACRO acceptance_curve(model, split_name := NULL, split_role := 'test') AS TABLE
WITH __pe_args AS (
    SELECT model::VARCHAR AS __pe_model, split_name::VARCHAR AS __pe_split, split_role::VARCHAR AS __pe_role
),
__pe_scored AS (
    SELECT __pe_r.score AS __pe_score, __pe_r.outcome_code AS __pe_code
    FROM __pe_args
    JOIN pick_predictions AS __pe_r ON __pe_r.model_id = __pe_args.__pe_model
    LEFT JOIN splits AS __pe_s
        ON __pe_s.pick_id = __pe_r.pick_id AND __pe_s.split = __pe_args.__pe_split
        AND __pe_s.role = __pe_args.__pe_role
    WHERE __pe_args.__pe_split IS NULL OR __pe_s.pick_id IS NOT NULL
),
__pe_per_score AS (
    SELECT __pe_score,
        count(*) AS __pe_n,
        count(*) FILTER (WHERE __pe_code <> 'success') AS __pe_failures,
        count(*) FILTER (WHERE __pe_code = 'no_pick') AS __pe_no_pick,
        count(*) FILTER (WHERE __pe_code = 'drop_in_tote') AS __pe_drop_in_tote,
        count(*) FILTER (WHERE __pe_code = 'amnesty') AS __pe_amnesty,
        count(*) FILTER (WHERE __pe_code = 'multipick') AS __pe_multipick,
        count(*) FILTER (WHERE __pe_code = 'mispick') AS __pe_mispick,
        count(*) FILTER (WHERE __pe_code = 'damage') AS __pe_damage
    FROM __pe_scored
    GROUP BY __pe_score
),
__pe_cumulative AS (
    SELECT __pe_score,
        sum(__pe_n) OVER __pe_w AS __pe_accepted,
        sum(__pe_failures) OVER __pe_w AS __pe_failures,
        sum(__pe_no_pick) OVER __pe_w AS __pe_no_pick,
        sum(__pe_drop_in_tote) OVER __pe_w AS __pe_drop_in_tote,
        sum(__pe_amnesty) OVER __pe_w AS __pe_amnesty,
        sum(__pe_multipick) OVER __pe_w AS __pe_multipick,
        sum(__pe_mispick) OVER __pe_w AS __pe_mispick,
        sum(__pe_damage) OVER __pe_w AS __pe_damage,
        sum(__pe_n) OVER () AS __pe_total
    FROM __pe_per_score
    WINDOW __pe_w AS (ORDER BY __pe_score DESC ROWS BETWEEN UNBOUNDED PRECEDING AND CURRENT ROW)
),
__pe_grid AS (SELECT round(__pe_g * 0.05, 2)::DOUBLE AS __pe_acceptance FROM range(1, 21) AS __pe_t(__pe_g)),
__pe_points AS (
    SELECT __pe_grid.__pe_acceptance, __pe_cumulative.*
    FROM __pe_grid
    JOIN __pe_cumulative
        ON __pe_cumulative.__pe_accepted >= ceil(__pe_grid.__pe_acceptance * __pe_cumulative.__pe_total - 1e-9)
    QUALIFY row_number() OVER (
        PARTITION BY __pe_grid.__pe_acceptance ORDER BY __pe_cumulative.__pe_accepted) = 1
)
SELECT
    __pe_acceptance AS acceptance,
    __pe_score AS threshold,
    __pe_accepted / __pe_total AS realised_acceptance,
    __pe_accepted::BIGINT AS n_accepted,
    __pe_failures::BIGINT AS n_failures,
    __pe_failures / __pe_accepted AS failure_rate,
    wilson_low(__pe_failures, __pe_accepted) AS failure_rate_low,
    wilson_high(__pe_failures, __pe_accepted) AS failure_rate_high,
    __pe_no_pick / __pe_accepted AS no_pick_rate,
    __pe_drop_in_tote / __pe_accepted AS drop_in_tote_rate,
    __pe_amnesty / __pe_accepted AS amnesty_rate,
    __pe_multipick / __pe_accepted AS multipick_rate,
    __pe_mispick / __pe_accepted AS mispick_rate,
    __pe_damage / __pe_accepted AS damage_rate
FROM __pe_points
ORDER BY __pe_acceptance;

-- Which failures a model avoids against a baseline at one acceptance rate (a share, e.g. 0.8), on the
-- picks both scored: per failure code, the rate among each one's accepted picks and the relative change
-- model / baseline - 1 (NULL where the baseline has none). The point estimates of
-- pickeval.metrics.failure_breakdown. Example:
-- FROM failure_breakdown(run_model('shallow'), 'picker', 0.8, split_name := current_split()).
CREATE OR REPLACE MACRO failure_breakdown(model, baseline, rate, split_name := NULL, split_role := 'test') AS TABLE
WITH __pe_args AS (
    SELECT model::VARCHAR AS __pe_model, baseline::VARCHAR AS __pe_baseline, rate::DOUBLE AS __pe_rate,
        split_name::VARCHAR AS __pe_split, split_role::VARCHAR AS __pe_role
),
__pe_both AS (
    SELECT __pe_m.outcome_code AS __pe_code, __pe_m.score AS __pe_model_score,
        __pe_b.score AS __pe_baseline_score, __pe_args.__pe_rate
    FROM __pe_args
    JOIN pick_predictions AS __pe_m ON __pe_m.model_id = __pe_args.__pe_model
    JOIN pick_predictions AS __pe_b ON __pe_b.pick_id = __pe_m.pick_id AND __pe_b.model_id = __pe_args.__pe_baseline
    LEFT JOIN splits AS __pe_s
        ON __pe_s.pick_id = __pe_m.pick_id AND __pe_s.split = __pe_args.__pe_split
        AND __pe_s.role = __pe_args.__pe_role
    WHERE __pe_args.__pe_split IS NULL OR __pe_s.pick_id IS NOT NULL
),
__pe_ranked AS (
    SELECT *,
        row_number() OVER (ORDER BY __pe_model_score DESC) AS __pe_model_k,
        row_number() OVER (ORDER BY __pe_baseline_score DESC) AS __pe_baseline_k,
        ceil(__pe_rate * count(*) OVER () - 1e-9) AS __pe_need
    FROM __pe_both
),
__pe_thresholds AS (
    SELECT
        coalesce(max(__pe_model_score) FILTER (WHERE __pe_model_k = __pe_need), 'inf'::DOUBLE) AS __pe_model_t,
        coalesce(max(__pe_baseline_score) FILTER (WHERE __pe_baseline_k = __pe_need), 'inf'::DOUBLE)
            AS __pe_baseline_t
    FROM __pe_ranked
),
__pe_accepted AS (
    SELECT
        count(*) FILTER (WHERE __pe_model_score >= __pe_model_t) AS __pe_model_accepted,
        count(*) FILTER (WHERE __pe_baseline_score >= __pe_baseline_t) AS __pe_baseline_accepted
    FROM __pe_both, __pe_thresholds
),
__pe_counts AS (
    SELECT __pe_code,
        count(*) FILTER (WHERE __pe_model_score >= __pe_model_t) AS __pe_model_failures,
        count(*) FILTER (WHERE __pe_baseline_score >= __pe_baseline_t) AS __pe_baseline_failures
    FROM __pe_both, __pe_thresholds
    GROUP BY __pe_code
),
__pe_codes AS (
    SELECT * FROM (VALUES (1, 'no_pick'), (2, 'drop_in_tote'), (3, 'amnesty'), (4, 'multipick'),
                          (5, 'mispick'), (6, 'damage')) AS __pe_v(__pe_outcome, __pe_code)
)
SELECT
    __pe_codes.__pe_code AS outcome_code,
    coalesce(__pe_counts.__pe_model_failures, 0)::BIGINT AS model_failures,
    __pe_accepted.__pe_model_accepted::BIGINT AS model_accepted,
    coalesce(__pe_counts.__pe_model_failures, 0) / nullif(__pe_accepted.__pe_model_accepted, 0) AS model_rate,
    coalesce(__pe_counts.__pe_baseline_failures, 0)::BIGINT AS baseline_failures,
    __pe_accepted.__pe_baseline_accepted::BIGINT AS baseline_accepted,
    coalesce(__pe_counts.__pe_baseline_failures, 0) / nullif(__pe_accepted.__pe_baseline_accepted, 0)
        AS baseline_rate,
    (coalesce(__pe_counts.__pe_model_failures, 0) / nullif(__pe_accepted.__pe_model_accepted, 0))
        / nullif(coalesce(__pe_counts.__pe_baseline_failures, 0)
                 / nullif(__pe_accepted.__pe_baseline_accepted, 0), 0) - 1 AS relative_change
FROM __pe_codes
LEFT JOIN __pe_counts ON __pe_counts.__pe_code = __pe_codes.__pe_code
CROSS JOIN __pe_accepted
ORDER BY __pe_codes.__pe_outcome;

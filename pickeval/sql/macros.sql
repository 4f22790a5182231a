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

"""Read a campaign's output folder with DuckDB, an independent Parquet reader, and check it.

    python3 scripts/check_parquet.py DIR

Exits non-zero with a message when a file does not open, a column is missing or has the wrong
type, row counts disagree, or nulls are not where they belong.
"""

import sys

import duckdb


def main(folder: str) -> None:
    con = duckdb.connect()

    def q(sql: str):
        return con.execute(sql).fetchall()

    def columns(name: str) -> dict[str, str]:
        rows = q(f"DESCRIBE SELECT * FROM read_parquet('{folder}/{name}')")
        return {r[0]: r[1] for r in rows}

    expect = {
        "runs.parquet": {"run_id": "UBIGINT", "K_aero": "DOUBLE", "F_0": "DOUBLE",
                         "sigma_y": "DOUBLE", "B": "DOUBLE", "J": "DOUBLE", "K_L": "DOUBLE",
                         "M": "DOUBLE", "F_V": "DOUBLE", "fault_kind": "VARCHAR",
                         "engaged_s": "DOUBLE", "released_s": "DOUBLE", "diverged": "BOOLEAN",
                         "diverged_reason": "VARCHAR", "peak_ratio_pi": "DOUBLE",
                         "peak_ratio_fo": "DOUBLE"},
        "scores.parquet": {"run_id": "UBIGINT", "detector": "VARCHAR", "gamma": "DOUBLE",
                           "n_c": "UINTEGER", "false_alarm": "BOOLEAN",
                           "fa_episodes": "UINTEGER", "fa_time_s": "DOUBLE",
                           "detected": "BOOLEAN", "latency_s": "DOUBLE"},
        "summary.parquet": {"detector": "VARCHAR", "gamma": "DOUBLE", "n_c": "UINTEGER",
                            "runs": "UBIGINT", "fault_runs": "UBIGINT", "fa_prob": "DOUBLE",
                            "fa_lo": "DOUBLE", "fa_hi": "DOUBLE", "md_prob": "DOUBLE",
                            "md_lo": "DOUBLE", "md_hi": "DOUBLE", "lat_p50": "DOUBLE",
                            "lat_p95": "DOUBLE", "lat_p99": "DOUBLE", "lat_max": "DOUBLE",
                            "fa_per_hour": "DOUBLE"},
    }
    for name, cols in expect.items():
        have = columns(name)
        for col, typ in cols.items():
            if have.get(col) != typ:
                sys.exit(f"{name}: column {col} is {have.get(col)}, expected {typ}")

    runs = q(f"SELECT count(*) FROM '{folder}/runs.parquet'")[0][0]
    detectors, points = q(
        f"SELECT count(DISTINCT detector), count(DISTINCT (gamma, n_c)) FROM '{folder}/summary.parquet'"
    )[0]
    scores = q(f"SELECT count(*) FROM '{folder}/scores.parquet'")[0][0]
    if scores != runs * detectors * points:
        sys.exit(f"scores.parquet has {scores} rows, expected {runs} x {detectors} x {points}")

    # Nulls are real: `detected` is null exactly in the runs where no fault engaged.
    bad = q(f"""
        SELECT count(*) FROM '{folder}/scores.parquet' s JOIN '{folder}/runs.parquet' r USING (run_id)
        WHERE (s.detected IS NULL) <> (r.engaged_s IS NULL)
    """)[0][0]
    if bad:
        sys.exit(f"{bad} score rows have `detected` null where a fault engaged, or the reverse")

    # The summary agrees with the scores it came from.
    mismatch = q(f"""
        WITH counted AS (SELECT run_id FROM '{folder}/runs.parquet' WHERE NOT diverged),
        agg AS (
            SELECT detector, gamma, n_c, count(*) FILTER (WHERE false_alarm) AS fa_runs,
                   count(*) FILTER (WHERE detected = false) AS missed
            FROM '{folder}/scores.parquet' JOIN counted USING (run_id)
            GROUP BY detector, gamma, n_c)
        SELECT count(*) FROM agg JOIN '{folder}/summary.parquet' s USING (detector, gamma, n_c)
        WHERE agg.fa_runs <> s.fa_runs OR agg.missed <> s.missed
    """)[0][0]
    if mismatch:
        sys.exit(f"{mismatch} summary rows disagree with scores.parquet")

    meta = q(f"SELECT key::VARCHAR, value::VARCHAR FROM parquet_kv_metadata('{folder}/summary.parquet')")
    keys = {k for k, _ in meta}
    for key in ("eha_mc.version", "eha_mc.interval_method", "eha_mc.campaign_toml"):
        if key not in keys:
            sys.exit(f"summary.parquet footer lacks {key}: has {sorted(keys)}")
    print(f"duckdb {duckdb.__version__}: {runs} runs, {scores} scores, "
          f"{detectors * points} summary rows read and consistent")


if __name__ == "__main__":
    main(sys.argv[1])

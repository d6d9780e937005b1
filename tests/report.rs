//! `report` writes every figure with data in it, for a simulation and for a campaign.

mod common;

use std::path::Path;

const PAPER: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/campaigns/paper.toml");

fn eha_mc(args: &[&str]) -> String {
    common::ok(common::eha_mc(args, None))
}

/// Every figure the page names exists and draws data: at least `points` coordinates in its
/// polylines, or at least `rects` filled rectangles (bars).
fn check_figures(report: &Path, figures: &[(&str, usize, usize)]) {
    let page = std::fs::read_to_string(report.join("report.md")).unwrap();
    for (file, points, rects) in figures {
        assert!(
            page.contains(&format!("]({file})")),
            "report.md does not show {file}"
        );
        let svg =
            std::fs::read_to_string(report.join(file)).unwrap_or_else(|e| panic!("{file}: {e}"));
        let coords: usize = svg
            .split("<polyline")
            .skip(1)
            .map(|p| {
                p.split("points=\"")
                    .nth(1)
                    .map_or(0, |s| s.split('"').next().unwrap().split(' ').count())
            })
            .sum();
        let bars = svg.matches("<rect").count();
        assert!(
            coords >= *points && bars >= *rects,
            "{file}: {coords} points, {bars} rects"
        );
    }
}

#[test]
fn trace_report_has_the_papers_figures_and_comparison() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("paper");
    eha_mc(&["simulate", PAPER, "--out", out.to_str().unwrap()]);
    eha_mc(&["report", out.to_str().unwrap()]);
    let report = out.join("report");
    check_figures(
        &report,
        &[
            ("fig2_command.svg", 1000, 0),
            ("fig3_position.svg", 1000, 1),
            ("fig4_aero.svg", 1000, 1),
            ("fig5_estimates.svg", 2000, 1),
            ("fig6_decisions.svg", 1000, 1),
        ],
    );
    let page = std::fs::read_to_string(report.join("report.md")).unwrap();
    assert!(
        page.contains("## Comparison with the paper") && page.contains("27.15"),
        "{page}"
    );
    assert!(page.contains("clipped at +-500 N"));
}

#[test]
fn campaign_report_has_every_figure_and_the_findings() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("small.toml");
    let text = std::fs::read_to_string(PAPER)
        .unwrap()
        .replace("runs = 1", "runs = 40")
        .replace("duration_s = 40.0", "duration_s = 8.0")
        .replace(
            "f_0 = 25.0 ",
            "f_0 = { dist = \"uniform\", min = -50.0, max = 50.0 }",
        )
        .replace(
            "sigma_y = 0.0 ",
            "sigma_y = { dist = \"log_uniform\", min = 1e-5, max = 1e-4 }",
        )
        .replace(
            "onset_s = 20.0",
            "onset_s = { dist = \"uniform\", min = 1.0, max = 6.0 }",
        )
        .replace("duration_s = 10.0", "duration_s = 1.0")
        .replace("jam = 1.0", "jam = 1.0\nnone = 1.0");
    std::fs::write(&file, text).unwrap();
    let out = dir.path().join("campaign");
    eha_mc(&[
        "campaign",
        file.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    eha_mc(&[
        "report",
        out.to_str().unwrap(),
        "--out",
        dir.path().join("rep").to_str().unwrap(),
        "--max-false-alarm",
        "0.5",
    ]);
    let report = dir.path().join("rep");
    check_figures(
        &report,
        &[
            ("fa_vs_gamma.svg", 4 * 4, 0),
            ("md_vs_gamma.svg", 4 * 4, 0),
            ("latency_vs_gamma.svg", 6 * 4, 0),
            ("tradeoff.svg", 4 * 4, 0),
            ("latency_hist.svg", 40, 0),
            ("drivers.svg", 0, 1 + 2),
        ],
    );
    let page = std::fs::read_to_string(report.join("report.md")).unwrap();
    for text in [
        "## Findings",
        "## Headline numbers",
        "Wilson",
        "are driven most by",
        "```toml",
    ] {
        assert!(page.contains(text), "missing {text}:\n{page}");
    }
}

#[test]
fn report_of_a_folder_without_results_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    common::refused(
        common::eha_mc(&["report", common::arg(dir.path())], None),
        &["neither summary.parquet"],
    );
    assert!(!dir.path().join("report").exists());
}

//! A sweep's report: `summary.json` (counts, rates with their Wilson intervals, criteria, metric
//! quantiles, the worst trials), `report.html` (the same for a person, one page) and SVG plots of
//! the fall rate against each parameter and of metrics' distributions.

use super::results::{Manifest, Outcome, ResultsError, TrialRecord, write_atomically};
use crate::plots::PlotError;
use plotters::prelude::*;
use serde::{Deserialize, Serialize};
use std::cmp::Ordering;
use std::collections::{BTreeMap, BTreeSet};
use std::fmt::Write as _;
use std::path::Path;

/// The name of the summary in a sweep's folder.
pub const SUMMARY: &str = "summary.json";
/// The name of the HTML report in a sweep's folder.
pub const REPORT: &str = "report.html";

/// z for a two-sided 95 % interval.
const Z95: f64 = 1.959964;
/// Worst trials listed when the settings say 0.
const DEFAULT_WORST_COUNT: usize = 10;
/// Bins of a parameter in a fall-rate plot.
const FALL_RATE_BINS: usize = 10;
/// Bins of a metric's histogram.
const HISTOGRAM_BINS: usize = 20;
/// Size of every plot [px].
const PLOT_SIZE: (u32, u32) = (800, 500);
/// The plots' one colour (as in `plots.rs`).
const COLOR: RGBColor = RGBColor(31, 119, 180);

/// What the report is asked for (from the scenario's `[sweep]` table).
#[derive(Debug, Clone, Default)]
pub struct ReportSettings {
    /// The metric that ranks completed trials among the worst, higher is worse (None: rank by
    /// criteria only).
    pub worst_by: Option<String>,
    /// How many worst trials to list (0 means 10).
    pub worst_count: usize,
    /// Parameters to plot the fall rate against (empty: every parameter whose values are all
    /// numbers).
    pub plot_parameters: Vec<String>,
    /// Metrics whose distribution to plot (empty: `worst_by` if set, else every criterion's
    /// metric).
    pub distribution_metrics: Vec<String>,
}

/// Why a report could not be written.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// A file could not be written.
    #[error(transparent)]
    Results(#[from] ResultsError),
    /// A plot could not be drawn.
    #[error(transparent)]
    Plot(#[from] PlotError),
}

/// `summary.json`: the sweep's figures, for scripts and for comparing sweeps.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SweepSummary {
    /// The sweep's identity (from the manifest).
    pub sweep_id: String,
    /// The scenario's name.
    pub scenario: String,
    /// The sweep's seed.
    pub seed: u64,
    /// Trials in the whole sweep (every shard).
    pub trials: u64,
    /// Trials recorded (those the report is made of).
    pub recorded: u64,
    /// Recorded trials per outcome, by serde's name (`completed`, `timed_out`, …), every
    /// outcome listed.
    pub outcomes: BTreeMap<String, u64>,
    /// Completed trials in which a robot fell.
    pub falls: u64,
    /// Falls per completed trial (0 when none completed).
    pub fall_rate: f64,
    /// The fall rate's 95 % Wilson interval.
    pub fall_rate_wilson95: [f64; 2],
    /// Trials that passed (completed, every criterion held, no fall).
    pub passed: u64,
    /// Passed per recorded trial (0 when none recorded).
    pub pass_rate: f64,
    /// The pass rate's 95 % Wilson interval.
    pub pass_rate_wilson95: [f64; 2],
    /// Each criterion over the completed trials, in the order they first appear.
    pub criteria: Vec<CriterionSummary>,
    /// Each metric's quantiles over the completed trials' finite values.
    pub metrics: BTreeMap<String, MetricQuantiles>,
    /// The worst trials, most severe first.
    pub worst: Vec<WorstTrial>,
    /// The plots written, as file names in the sweep's folder.
    pub plots: Vec<String>,
}

/// How often one criterion held.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CriterionSummary {
    /// `metric op threshold`, e.g. `max_tilt_deg < 25`.
    pub criterion: String,
    /// Completed trials that judged it.
    pub judged: u64,
    /// Those in which it held.
    pub held: u64,
    /// held / judged.
    pub rate: f64,
}

/// One metric's distribution over the completed trials.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MetricQuantiles {
    /// Finite values.
    pub count: u64,
    /// Their mean.
    pub mean: f64,
    /// The smallest.
    pub min: f64,
    /// 5th percentile.
    pub p05: f64,
    /// 25th percentile.
    pub p25: f64,
    /// Median.
    pub p50: f64,
    /// 75th percentile.
    pub p75: f64,
    /// 95th percentile.
    pub p95: f64,
    /// The largest.
    pub max: f64,
}

/// One of the worst trials: what went wrong and the command that runs it again alone.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WorstTrial {
    /// The trial's index.
    pub trial: u64,
    /// The run's seed.
    pub seed: u64,
    /// How it ended.
    pub outcome: Outcome,
    /// Whether a robot fell.
    pub fell: bool,
    /// Whether it passed.
    pub passed: bool,
    /// The criteria that did not hold, as `metric op threshold`.
    pub failed_criteria: Vec<String>,
    /// The `worst_by` metric's value (None when not set, missing or not finite).
    pub worst_by_value: Option<f64>,
    /// What went wrong, for every outcome but `completed`.
    pub error: Option<String>,
    /// The command that runs this trial alone.
    pub command: String,
}

/// The 95 % Wilson score interval of a proportion `successes / trials`: unlike the normal
/// approximation it stays inside [0, 1] and is not empty at 0 or n successes. No trials: (0, 1).
pub fn wilson_interval(successes: u64, trials: u64) -> (f64, f64) {
    if trials == 0 {
        return (0.0, 1.0);
    }
    let k = successes.min(trials);
    let n = trials as f64;
    let p = k as f64 / n;
    let z2 = Z95 * Z95;
    let denominator = 1.0 + z2 / n;
    let centre = (p + z2 / (2.0 * n)) / denominator;
    let half = Z95 * (p * (1.0 - p) / n + z2 / (4.0 * n * n)).sqrt() / denominator;
    // At 0 and n the bound is exactly 0 or 1; rounding would leave a speck either side.
    let lo = if k == 0 { 0.0 } else { (centre - half).max(0.0) };
    let hi = if k == trials { 1.0 } else { (centre + half).min(1.0) };
    (lo, hi)
}

/// The `q` quantile (0 ≤ q ≤ 1) of `sorted` (ascending, not empty), interpolated linearly
/// between the closest ranks: R's type 7, numpy's default.
///
/// # Panics
/// When `sorted` is empty.
pub fn quantile(sorted: &[f64], q: f64) -> f64 {
    assert!(!sorted.is_empty(), "the quantile of no values");
    let h = (sorted.len() - 1) as f64 * q.clamp(0.0, 1.0);
    let below = h.floor() as usize;
    let above = h.ceil() as usize;
    sorted[below] + (h - below as f64) * (sorted[above] - sorted[below])
}

/// Writes `summary.json`, `report.html` and the SVG plots into `dir`, and returns the summary.
pub fn write_report(
    dir: &Path,
    manifest: &Manifest,
    records: &[TrialRecord],
    settings: &ReportSettings,
) -> Result<SweepSummary, ReportError> {
    let mut summary = summarise(manifest, records, settings);
    summary.plots = write_plots(dir, manifest, records, settings)?;
    let json = serde_json::to_string_pretty(&summary).expect("a summary serialises");
    write_atomically(&dir.join(SUMMARY), (json + "\n").as_bytes())?;
    let mut html = String::new();
    render_html(&mut html, manifest, &summary, settings).expect("writing to a String succeeds");
    write_atomically(&dir.join(REPORT), html.as_bytes())?;
    Ok(summary)
}

fn completed(record: &TrialRecord) -> bool {
    record.outcome == Outcome::Completed
}

fn fell(record: &TrialRecord) -> bool {
    completed(record) && record.fell
}

fn failed_criteria(record: &TrialRecord) -> usize {
    record.criteria.iter().filter(|c| !c.ok).count()
}

/// Completed, no fall, passed: nothing to look into.
fn clean(record: &TrialRecord) -> bool {
    completed(record) && !record.fell && record.passed && failed_criteria(record) == 0
}

/// A metric's value when present and finite.
fn metric(record: &TrialRecord, name: &str) -> Option<f64> {
    record.metrics.get(name).copied().flatten().filter(|v| v.is_finite())
}

fn criterion_name(metric: &str, op: &str, threshold: f64) -> String {
    format!("{metric} {op} {threshold}")
}

fn rate(count: u64, of: u64) -> f64 {
    if of == 0 { 0.0 } else { count as f64 / of as f64 }
}

fn summarise(
    manifest: &Manifest,
    records: &[TrialRecord],
    settings: &ReportSettings,
) -> SweepSummary {
    let mut outcomes: BTreeMap<String, u64> =
        Outcome::ALL.iter().map(|&o| (Outcome::name(o).to_owned(), 0)).collect();
    for record in records {
        *outcomes.entry(Outcome::name(record.outcome).to_owned()).or_default() += 1;
    }
    let recorded = records.len() as u64;
    let completed_count = records.iter().filter(|r| completed(r)).count() as u64;
    let falls = records.iter().filter(|r| fell(r)).count() as u64;
    let passed = records.iter().filter(|r| completed(r) && r.passed).count() as u64;
    let (fall_lo, fall_hi) = wilson_interval(falls, completed_count);
    let (pass_lo, pass_hi) = wilson_interval(passed, recorded);
    SweepSummary {
        sweep_id: manifest.sweep_id.clone(),
        scenario: manifest.scenario.clone(),
        seed: manifest.seed,
        trials: manifest.trials,
        recorded,
        outcomes,
        falls,
        fall_rate: rate(falls, completed_count),
        fall_rate_wilson95: [fall_lo, fall_hi],
        passed,
        pass_rate: rate(passed, recorded),
        pass_rate_wilson95: [pass_lo, pass_hi],
        criteria: criteria_summary(records),
        metrics: metric_quantiles(records),
        worst: worst_trials(records, settings),
        plots: Vec::new(),
    }
}

fn criteria_summary(records: &[TrialRecord]) -> Vec<CriterionSummary> {
    let mut summaries: Vec<CriterionSummary> = Vec::new();
    for criterion in records.iter().filter(|r| completed(r)).flat_map(|r| &r.criteria) {
        let name = criterion_name(&criterion.metric, &criterion.op, criterion.threshold);
        let index = match summaries.iter().position(|s| s.criterion == name) {
            Some(index) => index,
            None => {
                summaries.push(CriterionSummary { criterion: name, judged: 0, held: 0, rate: 0.0 });
                summaries.len() - 1
            }
        };
        let summary = &mut summaries[index];
        summary.judged += 1;
        summary.held += u64::from(criterion.ok);
    }
    for summary in &mut summaries {
        summary.rate = rate(summary.held, summary.judged);
    }
    summaries
}

/// Every metric's finite values over the completed trials, sorted ascending.
fn metric_values(records: &[TrialRecord]) -> BTreeMap<String, Vec<f64>> {
    let mut values: BTreeMap<String, Vec<f64>> = BTreeMap::new();
    for record in records.iter().filter(|r| completed(r)) {
        for (name, value) in &record.metrics {
            if let Some(v) = value.filter(|v| v.is_finite()) {
                values.entry(name.clone()).or_default().push(v);
            }
        }
    }
    for list in values.values_mut() {
        list.sort_by(f64::total_cmp);
    }
    values
}

fn metric_quantiles(records: &[TrialRecord]) -> BTreeMap<String, MetricQuantiles> {
    metric_values(records)
        .into_iter()
        .map(|(name, sorted)| {
            // A running mean: a sum of large values could overflow where the mean does not.
            let mean =
                sorted.iter().enumerate().fold(0.0, |m, (i, v)| m + (v - m) / (i + 1) as f64);
            let quantiles = MetricQuantiles {
                count: sorted.len() as u64,
                mean,
                min: sorted[0],
                p05: quantile(&sorted, 0.05),
                p25: quantile(&sorted, 0.25),
                p50: quantile(&sorted, 0.5),
                p75: quantile(&sorted, 0.75),
                p95: quantile(&sorted, 0.95),
                max: sorted[sorted.len() - 1],
            };
            (name, quantiles)
        })
        .collect()
}

/// How far an outcome is from a run that ended normally: lower is more severe.
fn outcome_severity(outcome: Outcome) -> u8 {
    match outcome {
        Outcome::Crashed => 0,
        Outcome::TimedOut => 1,
        Outcome::Failed => 2,
        Outcome::Invalid => 3,
        Outcome::Completed => 4,
    }
}

/// The worst trials' order, most severe first: an outcome other than completed, then a fall,
/// then more failed criteria, then the `worst_by` metric descending (missing first), then the
/// trial's index.
fn worst_first(a: &TrialRecord, b: &TrialRecord, worst_by: Option<&str>) -> Ordering {
    let by_metric = || match worst_by {
        None => Ordering::Equal,
        Some(name) => match (metric(a, name), metric(b, name)) {
            (None, None) => Ordering::Equal,
            (None, Some(_)) => Ordering::Less,
            (Some(_), None) => Ordering::Greater,
            (Some(x), Some(y)) => y.total_cmp(&x),
        },
    };
    outcome_severity(a.outcome)
        .cmp(&outcome_severity(b.outcome))
        .then(fell(b).cmp(&fell(a)))
        .then(a.passed.cmp(&b.passed))
        .then(failed_criteria(b).cmp(&failed_criteria(a)))
        .then_with(by_metric)
        .then(a.trial.cmp(&b.trial))
}

/// The trials that are not clean, most severe first, then (when `worst_by` is set) the clean
/// ones with the highest values, up to the settings' count.
fn worst_trials(records: &[TrialRecord], settings: &ReportSettings) -> Vec<WorstTrial> {
    let worst_by = settings.worst_by.as_deref();
    let count = if settings.worst_count == 0 { DEFAULT_WORST_COUNT } else { settings.worst_count };
    let mut ranked: Vec<&TrialRecord> = records.iter().collect();
    ranked.sort_by(|a, b| worst_first(a, b, worst_by));
    // Every trial that is not clean sorts before every clean one.
    ranked
        .into_iter()
        .filter(|r| !clean(r) || worst_by.is_some())
        .take(count)
        .map(|r| WorstTrial {
            trial: r.trial,
            seed: r.seed,
            outcome: r.outcome,
            fell: r.fell,
            passed: r.passed,
            failed_criteria: r
                .criteria
                .iter()
                .filter(|c| !c.ok)
                .map(|c| criterion_name(&c.metric, &c.op, c.threshold))
                .collect(),
            worst_by_value: worst_by.and_then(|name| metric(r, name)),
            error: r.error.clone(),
            command: r.command.clone(),
        })
        .collect()
}

/// The parameters to plot: those asked for, else every one whose recorded values are all
/// numbers (the manifest's order, then any others the records hold).
fn plotted_parameters(
    manifest: &Manifest,
    records: &[TrialRecord],
    settings: &ReportSettings,
) -> Vec<String> {
    if !settings.plot_parameters.is_empty() {
        return settings.plot_parameters.clone();
    }
    let mut keys = manifest.parameters.clone();
    let recorded: BTreeSet<&String> = records.iter().flat_map(|r| r.parameters.keys()).collect();
    for key in recorded {
        if !keys.contains(key) {
            keys.push(key.clone());
        }
    }
    keys.retain(|key| {
        let mut values = records.iter().filter_map(|r| r.parameters.get(key)).peekable();
        values.peek().is_some() && values.all(|v| v.is_number())
    });
    keys
}

/// The metrics whose distribution to plot: those asked for, else `worst_by`, else every
/// criterion's metric.
fn plotted_metrics(records: &[TrialRecord], settings: &ReportSettings) -> Vec<String> {
    if !settings.distribution_metrics.is_empty() {
        return settings.distribution_metrics.clone();
    }
    if let Some(name) = &settings.worst_by {
        return vec![name.clone()];
    }
    let mut names: Vec<String> = Vec::new();
    for criterion in records.iter().filter(|r| completed(r)).flat_map(|r| &r.criteria) {
        if !names.contains(&criterion.metric) {
            names.push(criterion.metric.clone());
        }
    }
    names
}

/// `<prefix>_<key>.svg` with every character of the key but ASCII letters and digits made `_`,
/// numbered when two keys come out the same.
fn plot_file_name(prefix: &str, key: &str, taken: &mut BTreeSet<String>) -> String {
    let stem: String =
        key.chars().map(|c| if c.is_ascii_alphanumeric() { c } else { '_' }).collect();
    let mut name = format!("{prefix}_{stem}.svg");
    let mut number = 2;
    while taken.contains(&name) {
        name = format!("{prefix}_{stem}_{number}.svg");
        number += 1;
    }
    taken.insert(name.clone());
    name
}

/// The bin of `value` among `bins` equal bins of `width` from `lo` (the top edge in the last).
fn bin_index(value: f64, lo: f64, width: f64, bins: usize) -> usize {
    (((value - lo) / width).floor().max(0.0) as usize).min(bins - 1)
}

/// Completed trials and their falls in one bin of a parameter.
#[derive(Debug, Clone, Copy, Default)]
struct FallBin {
    trials: u64,
    falls: u64,
}

fn write_plots(
    dir: &Path,
    manifest: &Manifest,
    records: &[TrialRecord],
    settings: &ReportSettings,
) -> Result<Vec<String>, ReportError> {
    let mut taken = BTreeSet::new();
    let mut written = Vec::new();
    for key in plotted_parameters(manifest, records, settings) {
        let points: Vec<(f64, bool)> = records
            .iter()
            .filter(|r| completed(r))
            .filter_map(|r| r.parameters.get(&key)?.as_f64().map(|v| (v, r.fell)))
            .filter(|(v, _)| v.is_finite())
            .collect();
        let lo = points.iter().map(|p| p.0).fold(f64::INFINITY, f64::min);
        let hi = points.iter().map(|p| p.0).fold(f64::NEG_INFINITY, f64::max);
        // No values, or a constant parameter: nothing to plot against.
        if hi <= lo {
            continue;
        }
        let width = (hi - lo) / FALL_RATE_BINS as f64;
        let mut bins = [FallBin::default(); FALL_RATE_BINS];
        for &(value, fell) in &points {
            let bin = &mut bins[bin_index(value, lo, width, FALL_RATE_BINS)];
            bin.trials += 1;
            bin.falls += u64::from(fell);
        }
        let name = plot_file_name("fall_rate", &key, &mut taken);
        let path = dir.join(&name);
        let svg = fall_rate_svg(&path, &key, lo, hi, &bins)?;
        write_atomically(&path, svg.as_bytes())?;
        written.push(name);
    }
    let values = metric_values(records);
    for metric in plotted_metrics(records, settings) {
        let Some(sorted) = values.get(&metric) else { continue };
        let name = plot_file_name("distribution", &metric, &mut taken);
        let path = dir.join(&name);
        let svg = distribution_svg(&path, &metric, sorted)?;
        write_atomically(&path, svg.as_bytes())?;
        written.push(name);
    }
    Ok(written)
}

/// The fall rate per bin of a parameter over [lo, hi], a point at each bin's centre with its
/// Wilson interval as an error bar (empty bins left out).
fn fall_rate_svg(
    path: &Path,
    key: &str,
    lo: f64,
    hi: f64,
    bins: &[FallBin],
) -> Result<String, PlotError> {
    let fail =
        |e: &dyn std::fmt::Display| PlotError { path: path.to_owned(), message: e.to_string() };
    let width = (hi - lo) / bins.len() as f64;
    let trials: u64 = bins.iter().map(|b| b.trials).sum();
    let falls: u64 = bins.iter().map(|b| b.falls).sum();
    let title = format!("falls against {key}: {falls} in {trials} completed trials (95 % Wilson)");
    let points: Vec<(f64, f64, f64, f64)> = bins
        .iter()
        .enumerate()
        .filter(|(_, bin)| bin.trials > 0)
        .map(|(i, bin)| {
            let (below, above) = wilson_interval(bin.falls, bin.trials);
            (lo + (i as f64 + 0.5) * width, rate(bin.falls, bin.trials), below, above)
        })
        .collect();
    let cap = width * 0.15;
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, PLOT_SIZE).into_drawing_area();
        root.fill(&WHITE).map_err(|e| fail(&e))?;
        let root = root.titled(&title, ("sans-serif", 18)).map_err(|e| fail(&e))?;
        let mut chart = ChartBuilder::on(&root)
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(56)
            .build_cartesian_2d(lo..hi, 0.0..1.0)
            .map_err(|e| fail(&e))?;
        chart.configure_mesh().x_desc(key).y_desc("fall rate").draw().map_err(|e| fail(&e))?;
        let style = COLOR.stroke_width(2);
        chart
            .draw_series(points.iter().flat_map(|&(x, _, below, above)| {
                [
                    PathElement::new(vec![(x, below), (x, above)], style),
                    PathElement::new(vec![(x - cap, below), (x + cap, below)], style),
                    PathElement::new(vec![(x - cap, above), (x + cap, above)], style),
                ]
            }))
            .map_err(|e| fail(&e))?;
        chart
            .draw_series(points.iter().map(|&(x, y, _, _)| Circle::new((x, y), 4, COLOR.filled())))
            .map_err(|e| fail(&e))?;
        root.present().map_err(|e| fail(&e))?;
    }
    Ok(svg)
}

/// A histogram of a metric's values (sorted ascending, not empty).
fn distribution_svg(path: &Path, metric: &str, sorted: &[f64]) -> Result<String, PlotError> {
    let fail =
        |e: &dyn std::fmt::Display| PlotError { path: path.to_owned(), message: e.to_string() };
    let (mut lo, mut hi) = (sorted[0], sorted[sorted.len() - 1]);
    if hi <= lo {
        // One value: a bar of some width around it.
        let pad = if lo == 0.0 { 0.5 } else { lo.abs() * 0.05 };
        (lo, hi) = (lo - pad, hi + pad);
    }
    let width = (hi - lo) / HISTOGRAM_BINS as f64;
    let mut counts = [0u32; HISTOGRAM_BINS];
    for &value in sorted {
        counts[bin_index(value, lo, width, HISTOGRAM_BINS)] += 1;
    }
    let most = counts.iter().copied().max().unwrap_or(0);
    let top = most + (most / 10).max(1);
    let title = format!(
        "{metric} in {} completed trials: p05 {}, p50 {}, p95 {}",
        sorted.len(),
        number(quantile(sorted, 0.05)),
        number(quantile(sorted, 0.5)),
        number(quantile(sorted, 0.95)),
    );
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, PLOT_SIZE).into_drawing_area();
        root.fill(&WHITE).map_err(|e| fail(&e))?;
        let root = root.titled(&title, ("sans-serif", 18)).map_err(|e| fail(&e))?;
        let mut chart = ChartBuilder::on(&root)
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(56)
            .build_cartesian_2d(lo..hi, 0u32..top)
            .map_err(|e| fail(&e))?;
        chart.configure_mesh().x_desc(metric).y_desc("trials").draw().map_err(|e| fail(&e))?;
        chart
            .draw_series(counts.iter().enumerate().filter(|(_, c)| **c > 0).map(|(i, &c)| {
                let x0 = lo + i as f64 * width;
                Rectangle::new([(x0, 0), (x0 + width, c)], COLOR.mix(0.7).filled())
            }))
            .map_err(|e| fail(&e))?;
        root.present().map_err(|e| fail(&e))?;
    }
    Ok(svg)
}

/// `text` made safe inside HTML elements and attribute values.
fn escape(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for c in text.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&#39;"),
            c => out.push(c),
        }
    }
    out
}

/// A number for a person: four decimals, or scientific notation when very large or small.
fn number(value: f64) -> String {
    if value == 0.0 || (1e-3..1e6).contains(&value.abs()) {
        format!("{value:.4}")
    } else {
        format!("{value:.3e}")
    }
}

fn percent(value: f64) -> String {
    format!("{:.1} %", value * 100.0)
}

/// `count of total (rate, 95 % Wilson lo–hi)`.
fn proportion(count: u64, total: u64, rate: f64, interval: [f64; 2]) -> String {
    format!(
        "{count} of {total} ({}, 95 % Wilson {}–{})",
        percent(rate),
        percent(interval[0]),
        percent(interval[1])
    )
}

const STYLE: &str = "body{font-family:sans-serif;margin:2em;max-width:70em}\
table{border-collapse:collapse;margin-bottom:1.5em}\
th,td{border:1px solid #ccc;padding:0.25em 0.6em;text-align:left;vertical-align:top}\
th{background:#f0f0f0}td.n{text-align:right}\
code{white-space:pre-wrap;word-break:break-all}img{max-width:100%}";

fn render_html(
    out: &mut String,
    manifest: &Manifest,
    summary: &SweepSummary,
    settings: &ReportSettings,
) -> std::fmt::Result {
    let title = format!("Sweep of {} ({})", summary.scenario, summary.sweep_id);
    writeln!(out, "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">")?;
    writeln!(out, "<title>{}</title>\n<style>{STYLE}</style>\n</head>\n<body>", escape(&title))?;
    writeln!(out, "<h1>{}</h1>", escape(&title))?;
    writeln!(
        out,
        "<p>Scenario file <code>{}</code>, seed {}, backend {}, tandem {}.</p>",
        escape(&manifest.scenario_file),
        summary.seed,
        escape(&manifest.backend),
        escape(&manifest.tandem)
    )?;

    let completed = summary.outcomes.get(Outcome::name(Outcome::Completed)).copied().unwrap_or(0);
    writeln!(out, "<h2>Headline</h2>\n<table>")?;
    writeln!(
        out,
        "<tr><th>Trials recorded</th><td>{} of {}</td></tr>",
        summary.recorded, summary.trials
    )?;
    for (outcome, count) in &summary.outcomes {
        writeln!(out, "<tr><th>{}</th><td>{count}</td></tr>", escape(outcome))?;
    }
    writeln!(
        out,
        "<tr><th>Falls (of completed)</th><td>{}</td></tr>",
        escape(&proportion(
            summary.falls,
            completed,
            summary.fall_rate,
            summary.fall_rate_wilson95
        ))
    )?;
    writeln!(
        out,
        "<tr><th>Passed (of recorded)</th><td>{}</td></tr>\n</table>",
        escape(&proportion(
            summary.passed,
            summary.recorded,
            summary.pass_rate,
            summary.pass_rate_wilson95
        ))
    )?;

    writeln!(out, "<h2>Criteria (completed trials)</h2>")?;
    if summary.criteria.is_empty() {
        writeln!(out, "<p>No criteria were judged.</p>")?;
    } else {
        writeln!(
            out,
            "<table>\n<tr><th>criterion</th><th>judged</th><th>held</th><th>rate</th></tr>"
        )?;
        for c in &summary.criteria {
            writeln!(
                out,
                "<tr><td><code>{}</code></td><td class=\"n\">{}</td><td class=\"n\">{}</td>\
                 <td class=\"n\">{}</td></tr>",
                escape(&c.criterion),
                c.judged,
                c.held,
                percent(c.rate)
            )?;
        }
        writeln!(out, "</table>")?;
    }

    writeln!(out, "<h2>Metrics (completed trials, finite values)</h2>")?;
    if summary.metrics.is_empty() {
        writeln!(out, "<p>No metrics were recorded.</p>")?;
    } else {
        writeln!(out, "<table>\n<tr><th>metric</th><th>count</th><th>mean</th><th>min</th>")?;
        writeln!(
            out,
            "<th>p05</th><th>p25</th><th>p50</th><th>p75</th><th>p95</th><th>max</th></tr>"
        )?;
        for (name, m) in &summary.metrics {
            write!(
                out,
                "<tr><td><code>{}</code></td><td class=\"n\">{}</td>",
                escape(name),
                m.count
            )?;
            for value in [m.mean, m.min, m.p05, m.p25, m.p50, m.p75, m.p95, m.max] {
                write!(out, "<td class=\"n\">{}</td>", number(value))?;
            }
            writeln!(out, "</tr>")?;
        }
        writeln!(out, "</table>")?;
    }

    writeln!(out, "<h2>Worst trials</h2>")?;
    if summary.worst.is_empty() {
        writeln!(out, "<p>No trial ended early, fell or failed a criterion.</p>")?;
    } else {
        let worst_by = settings.worst_by.as_deref();
        let columns = if worst_by.is_some() { 8 } else { 7 };
        write!(out, "<table>\n<tr><th>trial</th><th>seed</th><th>outcome</th><th>fell</th>")?;
        write!(out, "<th>passed</th><th>failed criteria</th>")?;
        if let Some(name) = worst_by {
            write!(out, "<th><code>{}</code></th>", escape(name))?;
        }
        writeln!(out, "<th>error</th></tr>")?;
        for w in &summary.worst {
            write!(
                out,
                "<tr><td class=\"n\">{}</td><td class=\"n\">{}</td><td>{}</td><td>{}</td>\
                 <td>{}</td><td>{}</td>",
                w.trial,
                w.seed,
                Outcome::name(w.outcome),
                if w.fell { "yes" } else { "no" },
                if w.passed { "yes" } else { "no" },
                escape(&w.failed_criteria.join(", "))
            )?;
            if worst_by.is_some() {
                let value = w.worst_by_value.map_or_else(|| "missing".to_owned(), number);
                write!(out, "<td class=\"n\">{value}</td>")?;
            }
            writeln!(out, "<td>{}</td></tr>", escape(w.error.as_deref().unwrap_or("")))?;
            writeln!(
                out,
                "<tr><td colspan=\"{columns}\"><code>{}</code></td></tr>",
                escape(&w.command)
            )?;
        }
        writeln!(out, "</table>")?;
    }

    if !summary.plots.is_empty() {
        writeln!(out, "<h2>Plots</h2>")?;
        for plot in &summary.plots {
            let plot = escape(plot);
            writeln!(out, "<p><img src=\"{plot}\" alt=\"{plot}\"></p>")?;
        }
    }
    writeln!(out, "</body>\n</html>")
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sweep::results::{CriterionOutcome, Shard};

    fn close(a: f64, b: f64, tolerance: f64) -> bool {
        (a - b).abs() <= tolerance
    }

    #[test]
    fn wilson_of_no_successes_is_zero_to_closed_form() {
        let z2 = Z95 * Z95;
        for n in [1u64, 2, 5, 10, 100, 10_000] {
            let (lo, hi) = wilson_interval(0, n);
            assert_eq!(lo, 0.0);
            assert!(close(hi, z2 / (n as f64 + z2), 1e-12), "n = {n}: {hi}");
        }
        assert_eq!(wilson_interval(0, 0), (0.0, 1.0));
    }

    #[test]
    fn wilson_of_k_and_n_minus_k_are_mirror_images() {
        for n in [1u64, 3, 10, 37, 1000] {
            for k in 0..=n {
                let (lo, hi) = wilson_interval(k, n);
                let (mirror_lo, mirror_hi) = wilson_interval(n - k, n);
                assert!(close(lo, 1.0 - mirror_hi, 1e-12), "{k} of {n}");
                assert!(close(hi, 1.0 - mirror_lo, 1e-12), "{k} of {n}");
            }
        }
    }

    #[test]
    fn wilson_contains_the_estimate_and_shrinks_with_more_trials() {
        for n in [1u64, 4, 10, 50] {
            for k in 0..=n {
                let (lo, hi) = wilson_interval(k, n);
                let p = k as f64 / n as f64;
                assert!(lo <= p && p <= hi, "{k} of {n}: ({lo}, {hi})");
            }
        }
        let mut previous = f64::INFINITY;
        for scale in [1u64, 2, 4, 8, 16, 64] {
            let (lo, hi) = wilson_interval(3 * scale, 10 * scale);
            assert!(hi - lo < previous, "3/10 × {scale}");
            previous = hi - lo;
        }
    }

    #[test]
    fn wilson_matches_published_values() {
        let (lo, hi) = wilson_interval(0, 10);
        assert_eq!(lo, 0.0);
        assert!(close(hi, 0.2775, 1e-4), "{hi}");
        let (lo, hi) = wilson_interval(5, 10);
        assert!(close(lo, 0.2366, 1e-4), "{lo}");
        assert!(close(hi, 0.7634, 1e-4), "{hi}");
    }

    #[test]
    fn quantile_is_type_7() {
        let values = [1.0, 2.0, 3.0, 4.0, 5.0];
        assert_eq!(quantile(&values, 0.5), 3.0);
        assert_eq!(quantile(&values, 0.25), 2.0);
        assert_eq!(quantile(&values, 0.0), 1.0);
        assert_eq!(quantile(&values, 1.0), 5.0);
        // h = 4 × 0.1 = 0.4: 1 + 0.4 × (2 − 1).
        assert!(close(quantile(&values, 0.1), 1.4, 1e-12));
        assert_eq!(quantile(&[7.0], 0.3), 7.0);
    }

    #[test]
    fn quantile_of_two_values_is_linear() {
        let values = [10.0, 20.0];
        for q in [0.0, 0.05, 0.25, 0.5, 0.9, 1.0] {
            assert!(close(quantile(&values, q), 10.0 + 10.0 * q, 1e-12), "q = {q}");
        }
    }

    #[test]
    fn outcome_names_are_serdes() {
        for outcome in Outcome::ALL {
            assert_eq!(serde_json::to_value(outcome).ok(), Some(Outcome::name(outcome).into()));
        }
    }

    fn manifest() -> Manifest {
        Manifest {
            sweep_id: "0123456789abcdef".into(),
            scenario_file: "scenarios/push_recovery.toml".into(),
            scenario: "push_recovery".into(),
            trials: 40,
            seed: 7,
            parameters: vec!["force[0].velocity_mps".into(), "physics.friction".into()],
            backend: "rapier".into(),
            shard: Shard::WHOLE,
            tandem: "abc1234".into(),
            worst_by: None,
            plot: Vec::new(),
            distribution: Vec::new(),
        }
    }

    /// A completed trial judged on `max_tilt_deg < 25`.
    fn completed_trial(trial: u64, tilt: Option<f64>, fell: bool) -> TrialRecord {
        let ok = tilt.is_some_and(|t| t < 25.0);
        TrialRecord {
            trial,
            seed: 1000 + trial,
            parameters: BTreeMap::from([
                ("force[0].velocity_mps".to_owned(), serde_json::json!(0.1 * trial as f64)),
                (
                    "physics.friction".to_owned(),
                    serde_json::json!(0.4 + 0.02 * (trial % 10) as f64),
                ),
                ("terrain".to_owned(), serde_json::json!("flat")),
            ]),
            outcome: Outcome::Completed,
            passed: ok && !fell,
            fell,
            metrics: BTreeMap::from([
                ("max_tilt_deg".to_owned(), tilt),
                (
                    "slip_m".to_owned(),
                    if trial.is_multiple_of(3) { None } else { Some(0.01 * trial as f64) },
                ),
            ]),
            criteria: vec![CriterionOutcome {
                metric: "max_tilt_deg".into(),
                op: "<".into(),
                threshold: 25.0,
                value: tilt,
                ok,
            }],
            wall_s: 1.5,
            error: None,
            command: format!(
                "tandem run push_recovery.toml --seed {trial} --set 'v=<{trial}>' && true"
            ),
        }
    }

    fn ended_early(trial: u64, outcome: Outcome) -> TrialRecord {
        TrialRecord {
            outcome,
            passed: false,
            metrics: BTreeMap::new(),
            criteria: Vec::new(),
            error: Some(format!("{} <signal 11>", Outcome::name(outcome))),
            ..completed_trial(trial, None, false)
        }
    }

    fn order(records: &[TrialRecord], worst_by: Option<&str>) -> Vec<u64> {
        let mut ranked: Vec<&TrialRecord> = records.iter().collect();
        ranked.sort_by(|a, b| worst_first(a, b, worst_by));
        ranked.iter().map(|r| r.trial).collect()
    }

    #[test]
    fn worst_order_is_crash_then_fall_then_failed_criteria_then_clean() {
        let records = [
            completed_trial(0, Some(5.0), false),
            completed_trial(1, Some(30.0), false),
            completed_trial(2, Some(10.0), true),
            ended_early(3, Outcome::Crashed),
            ended_early(4, Outcome::Invalid),
            ended_early(5, Outcome::TimedOut),
            ended_early(6, Outcome::Failed),
        ];
        assert_eq!(order(&records, None), [3, 5, 6, 4, 2, 1, 0]);
        assert_eq!(order(&records, Some("max_tilt_deg")), [3, 5, 6, 4, 2, 1, 0]);
        // Without worst_by only the trials that are not clean are listed.
        let listed = worst_trials(&records, &ReportSettings::default());
        assert_eq!(listed.iter().map(|w| w.trial).collect::<Vec<_>>(), [3, 5, 6, 4, 2, 1]);
        assert_eq!(listed[5].failed_criteria, ["max_tilt_deg < 25"]);
    }

    #[test]
    fn worst_order_ranks_clean_trials_by_worst_by_descending() {
        let records = [
            completed_trial(0, Some(5.0), false),
            completed_trial(1, Some(20.0), false),
            completed_trial(2, Some(12.0), false),
            completed_trial(3, Some(12.0), false),
        ];
        assert_eq!(order(&records, Some("max_tilt_deg")), [1, 2, 3, 0]);
        // Without a metric, ties go by trial index.
        assert_eq!(order(&records, None), [0, 1, 2, 3]);
        let settings = ReportSettings {
            worst_by: Some("max_tilt_deg".into()),
            worst_count: 2,
            ..ReportSettings::default()
        };
        let listed = worst_trials(&records, &settings);
        assert_eq!(listed.iter().map(|w| w.trial).collect::<Vec<_>>(), [1, 2]);
        assert_eq!(listed[0].worst_by_value, Some(20.0));
    }

    fn temp_dir(name: &str) -> std::path::PathBuf {
        let dir = std::env::temp_dir().join(format!("tandem-report-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("a temporary folder");
        dir
    }

    #[test]
    fn write_report_writes_summary_html_and_plots() {
        let dir = temp_dir("write");
        // 30 trials: every fourth falls, tilts of 25° and more fail the criterion, and trial 8
        // crashed (with a stray `fell` that must not count: falls are of completed trials).
        let mut records: Vec<TrialRecord> =
            (0..30).map(|i| completed_trial(i, Some(i as f64), i.is_multiple_of(4))).collect();
        records[8] = TrialRecord { fell: true, ..ended_early(8, Outcome::Crashed) };
        let settings =
            ReportSettings { worst_by: Some("max_tilt_deg".into()), ..ReportSettings::default() };
        let summary = write_report(&dir, &manifest(), &records, &settings).expect("a report");

        assert_eq!(summary.recorded, 30);
        assert_eq!(summary.trials, 40);
        assert_eq!(summary.outcomes["completed"], 29);
        assert_eq!(summary.outcomes["crashed"], 1);
        assert_eq!(summary.outcomes["timed_out"], 0);
        // 0, 4, 12, 16, 20, 24, 28.
        assert_eq!(summary.falls, 7);
        assert_eq!(summary.fall_rate, 7.0 / 29.0);
        let (lo, hi) = wilson_interval(7, 29);
        assert_eq!(summary.fall_rate_wilson95, [lo, hi]);
        // Tilts 0..=24 but trial 8 and the falls 0, 4, 12, 16, 20, 24.
        assert_eq!(summary.passed, 18);
        assert_eq!(summary.pass_rate, 18.0 / 30.0);
        assert_eq!(summary.criteria.len(), 1);
        assert_eq!(summary.criteria[0].criterion, "max_tilt_deg < 25");
        assert_eq!(summary.criteria[0].judged, 29);
        assert_eq!(summary.criteria[0].held, 24);
        let tilt = &summary.metrics["max_tilt_deg"];
        assert_eq!((tilt.count, tilt.min, tilt.max), (29, 0.0, 29.0));
        assert_eq!(summary.metrics["slip_m"].count, 19);

        assert_eq!(summary.worst.len(), 10);
        assert_eq!(summary.worst[0].trial, 8);
        // Fell and failed the criterion, before the falls that held it.
        assert_eq!(summary.worst[1].trial, 28);
        assert_eq!(summary.worst[2].trial, 24);

        let text = std::fs::read_to_string(dir.join(SUMMARY)).expect("summary.json");
        let parsed: SweepSummary = serde_json::from_str(&text).expect("a summary");
        assert_eq!(parsed, summary);

        let html = std::fs::read_to_string(dir.join(REPORT)).expect("report.html");
        for worst in &summary.worst {
            assert!(html.contains(&format!("<code>{}</code>", escape(&worst.command))));
            assert!(!html.contains(&worst.command), "{} unescaped", worst.command);
        }
        assert!(html.contains("&lt;signal 11&gt;"));
        assert!(!html.contains("<script"));

        assert_eq!(
            summary.plots,
            [
                "fall_rate_force_0__velocity_mps.svg",
                "fall_rate_physics_friction.svg",
                "distribution_max_tilt_deg.svg"
            ]
        );
        for plot in &summary.plots {
            let svg = std::fs::read_to_string(dir.join(plot)).expect("a plot");
            assert!(svg.starts_with("<svg"), "{plot}");
            assert!(html.contains(&format!("<img src=\"{plot}\"")), "{plot}");
        }
        std::fs::remove_dir_all(&dir).expect("removing the temporary folder");
    }

    #[test]
    fn constant_and_text_parameters_are_not_plotted() {
        let dir = temp_dir("constant");
        let records: Vec<TrialRecord> = (0..5)
            .map(|i| {
                let mut r = completed_trial(i, Some(3.0), false);
                r.parameters.insert("physics.friction".into(), serde_json::json!(0.8));
                r
            })
            .collect();
        let summary = write_report(&dir, &manifest(), &records, &ReportSettings::default())
            .expect("a report");
        assert_eq!(
            summary.plots,
            ["fall_rate_force_0__velocity_mps.svg", "distribution_max_tilt_deg.svg"]
        );
        assert!(summary.worst.is_empty());
        assert_eq!(summary.fall_rate_wilson95[0], 0.0);
        for plot in &summary.plots {
            let svg = std::fs::read_to_string(dir.join(plot)).expect("a plot");
            assert!(svg.starts_with("<svg"), "{plot}");
        }
        std::fs::remove_dir_all(&dir).expect("removing the temporary folder");
    }
}

//! The bias-versus-noise-level table of docs/numerics.md ("Estimators with a noise model"):
//! `cargo run --release -p fdi --example noise_bias [runs] [duration_s]` (defaults 20 runs, 3 s).
//! Prints the markdown table and writes `out/noise_bias.json` (the rows). Environment:
//! `NOISE_BIAS_STDS` (σ list, m), `NOISE_BIAS_ESTIMATORS`, `NOISE_BIAS_DT` (s), `NOISE_BIAS_AR`
//! (the AR(1) coefficient per sample), `NOISE_BIAS_EXTRA` (estimator tables, TOML) and
//! `NOISE_BIAS_SETUP` (other scenario tables, TOML, e.g. `[plant]\nkind = "dc_motor"`).

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let mut study = fdi::noise_bias::BiasStudy::default();
    if let Some(r) = args.first() {
        study.runs = r.parse()?;
    }
    if let Some(d) = args.get(1) {
        study.duration = d.parse()?;
    }
    if let Ok(extra) = std::env::var("NOISE_BIAS_EXTRA") {
        // e.g. NOISE_BIAS_EXTRA=$'[estimator.iv]\nfilters = 6\n' (appended to every scenario)
        study.extra = extra.replace("\\n", "\n");
    }
    if let Ok(setup) = std::env::var("NOISE_BIAS_SETUP") {
        study.setup = setup.replace("\\n", "\n");
    }
    if let Ok(stds) = std::env::var("NOISE_BIAS_STDS") {
        study.stds = stds
            .split(',')
            .map(|s| s.trim().parse())
            .collect::<Result<_, _>>()?;
    }
    if let Ok(ar) = std::env::var("NOISE_BIAS_AR") {
        study.ar = ar.parse()?;
    }
    if let Ok(dt) = std::env::var("NOISE_BIAS_DT") {
        study.dt = dt.parse()?;
    }
    if let Ok(e) = std::env::var("NOISE_BIAS_ESTIMATORS") {
        study.estimators = e.split(',').map(|s| s.trim().to_string()).collect();
    }
    let rows = fdi::noise_bias::run(&fdi::plugins::builtin(), &study)?;
    println!(
        "dt = {} s, {} s runs, AR(1) ρ = {}, {} runs per cell\n",
        study.dt, study.duration, study.ar, study.runs
    );
    print!("{}", fdi::noise_bias::markdown(&rows));
    std::fs::create_dir_all("out")?;
    std::fs::write("out/noise_bias.json", serde_json::to_string_pretty(&rows)?)?;
    Ok(())
}

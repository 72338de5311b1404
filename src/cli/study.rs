//! `conav study`: the usability study rerun with simulated participants; `conav study
//! score`: the same measures of recorded trials.

use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{bail, Context, Result};
use clap::{Args, Subcommand};
use conav_protocol::Mode;
use conav_sim::resolve;
use conav_sim::study::measures::{measure, read_csv, write_csv, Measures};
use conav_sim::study::summary::{markdown_table, rows, summary_csv, tests_markdown, trials_csv};
use conav_sim::study::{arms::parse_arm, mode_name, run_all, Arm, Plan, MODES};

#[derive(Args)]
#[command(args_conflicts_with_subcommands = true)]
pub struct StudyArgs {
    #[command(subcommand)]
    command: Option<StudyCommand>,
    #[command(flatten)]
    run: RunArgs,
}

#[derive(Subcommand)]
enum StudyCommand {
    /// Score recorded trials (CSV: t,x,y,theta,forward,turn[,contact][,clearance]).
    Score(ScoreArgs),
}

#[derive(Args)]
struct RunArgs {
    /// How many simulated participants.
    #[arg(long, default_value_t = 21, value_name = "N")]
    participants: u32,
    /// Trials per participant and mode.
    #[arg(long, default_value_t = 2, value_name = "N")]
    reps: u32,
    /// The modes to compare, comma-separated.
    #[arg(long, default_value = "manual,shared,autonomous", value_name = "LIST")]
    modes: String,
    /// Built-in scenario name or scenario file (its `end` destination is the goal).
    #[arg(long, default_value = "corridor", value_name = "NAME|FILE")]
    scenario: String,
    /// Seed of the participants and every trial.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Trials run at once (default: one per core). The results do not depend on it.
    #[arg(long, value_name = "N")]
    jobs: Option<usize>,
    /// A configuration of the stack to compare, `NAME:KEY=VALUE[,KEY=VALUE]` (repeatable;
    /// e.g. `lag:sim.chair.command_latency_s=0.3`). Without one: the defaults, as `default`.
    #[arg(long, value_name = "NAME:KEY=VALUE,…")]
    arm: Vec<String>,
    /// Where the tables, the report and the trajectories go.
    #[arg(long, default_value = "study", value_name = "DIR")]
    out: PathBuf,
}

#[derive(Args)]
struct ScoreArgs {
    /// Trajectory files (docs/study.md gives the columns).
    #[arg(required = true, value_name = "TRAJECTORY.csv")]
    files: Vec<PathBuf>,
    /// The end of the route, `X,Y` (m): a trial reached it when it ends within 0.5 m.
    /// Without it every trial counts as reached.
    #[arg(long, value_name = "X,Y")]
    end: Option<String>,
    /// The stick's deadzone (fraction of full deflection).
    #[arg(long, default_value_t = 0.05)]
    deadzone: f64,
}

pub fn run(args: &StudyArgs) -> Result<()> {
    match &args.command {
        Some(StudyCommand::Score(s)) => score(s),
        None => study(&args.run),
    }
}

fn parse_modes(list: &str) -> Result<Vec<Mode>> {
    let mut out = Vec::new();
    for word in list.split(',').map(str::trim).filter(|w| !w.is_empty()) {
        let mode = MODES
            .iter()
            .copied()
            .find(|m| mode_name(*m) == word)
            .with_context(|| format!("--modes: {word:?} is not manual, shared or autonomous"))?;
        if !out.contains(&mode) {
            out.push(mode);
        }
    }
    if out.is_empty() {
        bail!("--modes: name at least one of manual, shared, autonomous");
    }
    Ok(out)
}

fn study(args: &RunArgs) -> Result<()> {
    if args.participants == 0 || args.reps == 0 {
        bail!("--participants and --reps must be at least 1");
    }
    let modes = parse_modes(&args.modes)?;
    let scenario = resolve(&args.scenario)?;
    if scenario.destination("end").is_none() {
        bail!(
            "--scenario {}: it has no destination named `end`, the study's goal",
            args.scenario
        );
    }
    let arms: Vec<Arm> = if args.arm.is_empty() {
        vec![parse_arm("default").map_err(anyhow::Error::msg)?]
    } else {
        args.arm
            .iter()
            .map(|a| parse_arm(a).map_err(|e| anyhow::anyhow!("--arm {e}")))
            .collect::<Result<_>>()?
    };
    let names: Vec<String> = arms.iter().map(|a| a.name.clone()).collect();
    if let Some(dup) = names
        .iter()
        .enumerate()
        .find(|(k, n)| names[..*k].contains(n))
    {
        bail!("--arm: the name {} is given twice", dup.1);
    }
    std::fs::create_dir_all(args.out.join("trajectories"))
        .with_context(|| format!("--out {}: cannot create it", args.out.display()))?;
    let jobs = args
        .jobs
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, usize::from))
        .max(1);
    let plan = Plan {
        participants: args.participants,
        reps: args.reps,
        modes: modes.clone(),
        arms,
        seed: args.seed,
    };
    let total = plan.trials().len();
    eprintln!(
        "conav study: {total} trials ({} participants × {} reps × {} modes × {} arms) in {} on {jobs} threads",
        args.participants,
        args.reps,
        modes.len(),
        names.len(),
        scenario.name
    );
    let started = Instant::now();
    let progress = |done: usize, total: usize| {
        let elapsed = started.elapsed().as_secs_f64();
        let eta = elapsed / done as f64 * (total - done) as f64;
        let filled = done * 30 / total.max(1);
        eprint!(
            "\r[{}{}] {done}/{total} trials, {:.0} s, ETA {:.0} s ",
            "#".repeat(filled),
            ".".repeat(30 - filled),
            elapsed,
            eta
        );
        let _ = std::io::stderr().flush();
    };
    let trials = run_all(&scenario, &plan, jobs, &progress);
    eprintln!();
    let wall_s = started.elapsed().as_secs_f64();
    let simulated: f64 = trials
        .iter()
        .map(|t| t.samples.last().map_or(0.0, |s| s.t))
        .sum();
    for t in &trials {
        let name = format!(
            "{}-p{:02}-{}-{}.csv",
            names[t.id.arm],
            t.id.participant + 1,
            mode_name(t.id.mode),
            t.id.rep + 1
        );
        write(
            &args.out.join("trajectories").join(name),
            &write_csv(&t.samples),
        )?;
    }
    let table_rows = rows(&trials, &names, &modes);
    write(&args.out.join("trials.csv"), &trials_csv(&trials, &names))?;
    write(&args.out.join("summary.csv"), &summary_csv(&table_rows))?;
    let table = markdown_table(&table_rows);
    let mode_labels: Vec<String> = modes.iter().map(|m| mode_name(*m).to_owned()).collect();
    let mut tests = String::new();
    for (a, arm) in names.iter().enumerate() {
        let of_arm: Vec<_> = trials.iter().filter(|t| t.id.arm == a).collect();
        let level =
            |t: &conav_sim::study::Trial| modes.iter().position(|m| *m == t.id.mode).unwrap_or(0);
        tests.push_str(&format!(
            "\n## Modes compared, arm {arm}\n\n{}",
            tests_markdown(&of_arm, &level, &mode_labels)
        ));
    }
    if names.len() > 1 {
        for &mode in &modes {
            let of_mode: Vec<_> = trials.iter().filter(|t| t.id.mode == mode).collect();
            let level = |t: &conav_sim::study::Trial| t.id.arm;
            tests.push_str(&format!(
                "\n## Arms compared, {} mode\n\n{}",
                mode_name(mode),
                tests_markdown(&of_mode, &level, &names)
            ));
        }
    }
    let report = format!(
        "# CoNav study: {} in simulation\n\n{} participants × {} repetitions × {} modes ({}), \
         arms: {}; seed {}. Trials that did not reach the end are left out of completion time and \
         trajectory length, and kept for the rest. Participants and their model: docs/study.md.\n\n\
         {table}\n{total} trials, {simulated:.0} s simulated in {wall_s:.0} s on {jobs} threads.\n{tests}",
        scenario.name,
        args.participants,
        args.reps,
        modes.len(),
        modes
            .iter()
            .map(|m| mode_name(*m))
            .collect::<Vec<_>>()
            .join(", "),
        names.join(", "),
        args.seed,
    );
    let figures = match crate::plots::study_figures(
        &args.out.join("figures"),
        &scenario.world,
        &trials,
        &names,
        &modes,
    ) {
        Ok(files) => format!(
            "\n## Figures\n\n{}\n",
            files
                .iter()
                .filter(|f| f.extension().is_some_and(|e| e == "svg"))
                .filter_map(|f| f
                    .file_name()
                    .map(|n| format!("![{0}](figures/{0})", n.to_string_lossy())))
                .collect::<Vec<_>>()
                .join("\n\n")
        ),
        Err(e) => {
            eprintln!("conav study: no figures: {e:#}");
            format!("\n## Figures\n\nNot drawn: {e:#}.\n")
        }
    };
    write(&args.out.join("report.md"), &format!("{report}{figures}"))?;
    println!("{table}");
    println!(
        "conav study: {total} trials, {simulated:.0} s simulated in {wall_s:.1} s; written to {}",
        args.out.display()
    );
    Ok(())
}

fn write(path: &Path, text: &str) -> Result<()> {
    std::fs::write(path, text).with_context(|| format!("cannot write {}", path.display()))
}

fn score(args: &ScoreArgs) -> Result<()> {
    let end = args
        .end
        .as_deref()
        .map(|e| -> Result<[f64; 2]> {
            let parts: Vec<f64> = e
                .split(',')
                .map(|p| p.trim().parse::<f64>())
                .collect::<Result<_, _>>()
                .ok()
                .filter(|v: &Vec<f64>| v.len() == 2 && v.iter().all(|x| x.is_finite()))
                .with_context(|| format!("--end {e:?}: expected X,Y in metres"))?;
            Ok([parts[0], parts[1]])
        })
        .transpose()?;
    if !(0.0..1.0).contains(&args.deadzone) {
        bail!("--deadzone must lie in [0, 1), got {}", args.deadzone);
    }
    println!("file,{}", Measures::CSV_HEADER);
    for file in &args.files {
        let text = std::fs::read_to_string(file)
            .with_context(|| format!("{}: cannot read it", file.display()))?;
        let samples = read_csv(&text).with_context(|| file.display().to_string())?;
        let Some(last) = samples.last() else {
            bail!("{}: no samples", file.display());
        };
        let reached = end.is_none_or(|e| (last.x - e[0]).hypot(last.y - e[1]) < 0.5);
        let m = measure(&samples, args.deadzone, reached);
        println!("{},{}", file.display(), m.csv());
    }
    Ok(())
}

//! The `uapa` binary: a thin command-line layer over `uapa-core`.

mod cli;
mod render;

use std::process::ExitCode;

use anyhow::{bail, Context, Result};
use clap::Parser;

use cli::{Cli, Command, Table};
use uapa_core::inspect::{self, Loaded};
use uapa_core::io::labels;
use uapa_core::{frames, PreferenceSet};

fn main() -> ExitCode {
    let cli = Cli::parse();
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Inspect {
            path,
            json,
            dataset,
        } => {
            let summary = inspect::inspect(&path)?;
            if let Some(ds) = dataset {
                let inspect::Summary::Preferences(p) = &summary else {
                    bail!(
                        "--dataset checks label files, but {} is a dataset",
                        path.display()
                    );
                };
                let Loaded::Store { store, .. } = inspect::load(&ds)? else {
                    bail!(
                        "--dataset must be a D4RL or robomimic file, {} is not",
                        ds.display()
                    );
                };
                inspect::check_labels(&path, &store)?;
                if !json {
                    println!(
                        "all {} segments lie inside {} ({} index space, {} rows)",
                        p.segments,
                        ds.display(),
                        p.index_space.as_str(),
                        inspect::rows_in(&store, p.index_space)
                    );
                }
            }
            if json {
                println!("{}", serde_json::to_string_pretty(&summary)?);
            } else {
                print!("{}", render::summary(&summary));
            }
            Ok(())
        }
        Command::Export { path, to, table } => {
            let mut df = match (inspect::load(&path)?, table) {
                (Loaded::Store { store, .. }, None | Some(Table::Transitions)) => {
                    frames::transitions(&store)?
                }
                (Loaded::Store { store, .. }, Some(Table::Episodes)) => frames::episodes(&store)?,
                (Loaded::Prefs { set, .. }, None | Some(Table::Votes)) => frames::votes(&set)?,
                (Loaded::Prefs { set, .. }, Some(Table::Pairs)) => frames::pairs(&set)?,
                (Loaded::Store { .. }, Some(t)) => {
                    bail!(
                        "{} is a dataset; table {t:?} needs preference labels",
                        path.display()
                    )
                }
                (Loaded::Prefs { .. }, Some(t)) => {
                    bail!(
                        "{} holds labels; table {t:?} needs a dataset",
                        path.display()
                    )
                }
            };
            frames::write(&mut df, &to)?;
            println!(
                "wrote {} rows × {} columns to {}",
                df.height(),
                df.width(),
                to.display()
            );
            Ok(())
        }
        Command::Import {
            inputs,
            out,
            group,
            round,
            segment_len,
            append,
        } => {
            if group.is_some() && inputs.len() > 1 {
                bail!(
                    "--group names one group; with several inputs each is named after its format"
                );
            }
            let mut set: Option<PreferenceSet> = if append && out.exists() {
                Some(PreferenceSet::load(&out)?)
            } else {
                None
            };
            for input in &inputs {
                let next = match inspect::detect(input)? {
                    inspect::Detected::Labels(files) => labels::import(
                        &files,
                        &labels::ImportOptions {
                            group: group.clone(),
                            round,
                            segment_len,
                        },
                    )?,
                    inspect::Detected::PrefSet => PreferenceSet::load(input)?,
                    other => bail!("{} is a {other:?} dataset, not labels", input.display()),
                };
                match &mut set {
                    None => set = Some(next),
                    Some(s) => {
                        let shared = s
                            .merge(&next)
                            .with_context(|| format!("merging {}", input.display()))?;
                        println!(
                            "{}: {} of its {} pairs coincide with pairs already in the set",
                            input.display(),
                            shared,
                            next.pairs.len()
                        );
                    }
                }
            }
            let set = set.expect("at least one input");
            set.save(&out)?;
            let s = inspect::summarise_prefs(&set, "uapa.prefset", &out);
            print!("{}", render::summary(&inspect::Summary::Preferences(s)));
            Ok(())
        }
    }
}

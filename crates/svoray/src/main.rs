//! `svoray`: the command line. Thin: it parses flags, calls the library crates and reports.
//! Every failure prints `error: ...` with its causes and exits with status 2.

mod backend;
mod bench;
mod cli;
mod config;
mod convert;
mod info;
mod output;
mod plot;
mod render;
mod view;
mod view_draw;

use clap::Parser;
use std::process::ExitCode;

/// `svoray gpus`: the adapters wgpu sees.
fn gpus() -> anyhow::Result<()> {
    let adapters = svo_gpu::list_adapters();
    if adapters.is_empty() {
        println!("no GPU adapters (software Vulkan: apt-get install mesa-vulkan-drivers libvulkan1)");
    }
    for a in adapters {
        println!(
            "{:<44} {:<14} {:<8} {}",
            a.label(),
            format!("{:?}", a.device_type),
            format!("{:?}", a.backend),
            a.driver
        );
    }
    Ok(())
}

/// `message` with every control character but the newline escaped: error messages quote file
/// names and file bytes, which must not drive the user's terminal.
fn printable(message: &str) -> String {
    message
        .chars()
        .map(|c| if c.is_control() && c != '\n' { c.escape_default().to_string() } else { c.to_string() })
        .collect()
}

fn main() -> ExitCode {
    let cli = cli::Cli::parse();
    let budget = cli.max_memory.unwrap_or_else(svo_scene::Budget::machine_default);
    let result = match cli.command {
        cli::Command::Render(args) => render::run(*args, &budget, &cli.mesh),
        cli::Command::Info(args) => info::run(args, &budget, &cli.mesh),
        cli::Command::Convert(args) => convert::run(args, &budget, &cli.mesh),
        cli::Command::Build(args) => convert::build(args, &budget, &cli.mesh),
        cli::Command::Gpus => gpus(),
        cli::Command::Bench(args) => bench::run(*args, &budget, &cli.mesh),
        cli::Command::View(args) => view::run(args, &budget, &cli.mesh),
        cli::Command::Compare(args) => output::compare(&args, &budget),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {}", printable(&format!("{e:#}")));
            ExitCode::from(2)
        }
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn control_characters_are_escaped() {
        assert_eq!(super::printable("a\u{1b}[2Jb\nc\r"), "a\\u{1b}[2Jb\nc\\r");
    }
}

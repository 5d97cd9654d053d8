//! `svoray`: the command line. Thin: it parses flags, calls the library crates and reports.
//! Every failure prints `error: ...` with its causes and exits with status 2.

mod bench;
mod cli;
mod convert;
mod info;
mod output;
mod plot;
mod render;
mod view;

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

fn main() -> ExitCode {
    let cli = cli::Cli::parse();
    let result = match cli.command {
        cli::Command::Render(args) => render::run(*args),
        cli::Command::Info(args) => info::run(args),
        cli::Command::Convert(args) => convert::run(args),
        cli::Command::Gpus => gpus(),
        cli::Command::Bench(args) => bench::run(*args),
        cli::Command::View(args) => view::run(args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(2)
        }
    }
}

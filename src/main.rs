use clap::Parser;

fn main() {
    castaway::verdict::install_panic_hook();
    let cli = castaway::cli::Cli::parse();
    if let Err(e) = castaway::cli::dispatch(cli) {
        eprintln!("error: {e}");
        let mut source = std::error::Error::source(&e);
        while let Some(s) = source {
            eprintln!("  caused by: {s}");
            source = s.source();
        }
        std::process::exit(castaway::cli::exit_code(&e));
    }
}

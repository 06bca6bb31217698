//! The `granshear` command line. Only this layer prints for people; the library returns
//! typed errors, and `anyhow` adds the context that names the file or field.
mod cli;

fn main() -> std::process::ExitCode {
    cli::main()
}

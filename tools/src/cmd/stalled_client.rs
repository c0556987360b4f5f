//! `kestrel stalled-client`.

use super::*;

#[derive(clap::Args)]
pub struct Args {
    pub addr: std::net::SocketAddr,
    pub seconds: f64,
}

pub fn run(a: Args) -> Result<(), CliError> {
    let Args { addr, seconds } = a;
    let c = kestrel_tools::stalled_client::StalledClient::start(addr);
    std::thread::sleep(std::time::Duration::from_secs_f64(seconds.max(0.0)));
    match c.finish() {
        Ok(n) => {
            println!("subscribed to {n} channels and read nothing");
            Ok(())
        }
        Err(e) => {
            Err(CliError::Failed(format!("{e}")))
        }
    }
}

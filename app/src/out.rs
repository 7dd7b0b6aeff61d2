//! Standard output that survives a closed pipe: `uapa … | head` must end quietly, as Unix
//! tools do, instead of panicking inside `println!`.

use std::io::Write;

/// Writes `s` to stdout. A closed pipe ends the process with status 0; any other write
/// error ends it with status 1 and a message.
pub fn emit(s: &str) {
    let mut o = std::io::stdout().lock();
    if let Err(e) = o.write_all(s.as_bytes()).and_then(|_| o.flush()) {
        if e.kind() == std::io::ErrorKind::BrokenPipe {
            std::process::exit(0);
        }
        eprintln!("error: writing to stdout: {e}");
        std::process::exit(1);
    }
}

/// `println!` through [`emit`].
#[macro_export]
macro_rules! outln {
    ($($t:tt)*) => {
        $crate::out::emit(&format!("{}\n", format_args!($($t)*)))
    };
}

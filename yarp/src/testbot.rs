//! A test robot of real YARP processes: `yarpserver`, and `yarpdev` serving
//! `fakeMotionControl` boards through `controlBoard_nws_yarp` (16 joints for the right arm,
//! 3 for the torso) at the real boards' 100 Hz, for the live tests and `catchds bench yarp`.
//! `scripts/yarp_robot.sh` starts the same robot from a shell.
//!
//! YARP comes from a build of `../shared/yarp/build_yarp.sh` (`make yarp`, into
//! [`default_dir`]). Each robot has a private configuration directory
//! (`YARP_CONFIG_HOME`, holding `yarp.conf`), so nothing is written to `~/.config`, and
//! `YARP_IP=127.0.0.1`. `yarpserver` gets `--read` so that it keeps the loopback address of
//! that file (with `--ip` alone it replaces loopback with the first other interface).
//! YARP binds its sockets to every interface whatever it registers: keep a test robot off
//! the network by running it in a network namespace with only loopback (`make yarp-test`
//! does).

use std::net::{SocketAddr, TcpListener};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use crate::name::NameServer;

/// Where `make yarp` builds YARP: `$CATCHDS_YARP`, or `~/.cache/catchds/yarp`.
pub fn default_dir() -> PathBuf {
    if let Some(d) = std::env::var_os("CATCHDS_YARP") {
        return PathBuf::from(d);
    }
    let home = std::env::var_os("HOME").map_or_else(|| PathBuf::from("/root"), PathBuf::from);
    home.join(".cache/catchds/yarp")
}

/// What can go wrong starting the robot.
#[derive(Debug, thiserror::Error)]
pub enum TestbotError {
    /// No YARP build.
    #[error("no YARP build in {0} (run `make yarp`, or set CATCHDS_YARP)")]
    NoYarp(PathBuf),
    /// A process failed to start or to register.
    #[error("{what}: {why}")]
    Start {
        /// Which process.
        what: String,
        /// Why.
        why: String,
    },
}

/// One of the robot's processes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Part {
    /// `yarpserver`.
    NameServer,
    /// The right arm's board.
    RightArm,
    /// The torso's board.
    Torso,
}

/// A running test robot; dropping it stops every process.
pub struct TestRobot {
    dir: PathBuf,
    conf: PathBuf,
    logs: PathBuf,
    port: u16,
    prefix: String,
    server: Option<Child>,
    arm: Option<Child>,
    torso: Option<Child>,
}

/// A port for yarpserver with the block after it free: the name server hands out the
/// ports after its own to the ports that register, so the block is taken below the
/// kernel's ephemeral range (32768 and up), where no outgoing connection's port can land
/// on it (one did, and yarpdev failed with "address conflict").
fn free_port() -> Result<u16, TestbotError> {
    const BLOCK: u16 = 64;
    let seed = std::process::id() as u64
        ^ std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_nanos() as u64);
    for k in 0..200u64 {
        let start = 10_000
            + ((seed
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(k * 1_442_695_040_888_963_407)
                >> 33)
                % 20_000) as u16;
        if (start..start + BLOCK).all(|p| TcpListener::bind(("127.0.0.1", p)).is_ok()) {
            return Ok(start);
        }
    }
    Err(TestbotError::Start {
        what: "a free port".into(),
        why: "no free block of 64 ports in 10000-30000".into(),
    })
}

impl TestRobot {
    /// Starts a robot named `prefix` (e.g. `/icub`) from the YARP build in `dir`, writing
    /// logs and configuration under `work`.
    pub fn start(dir: &Path, work: &Path, prefix: &str) -> Result<Self, TestbotError> {
        if !dir.join("bin/yarpserver").is_file() || !dir.join("bin/yarpdev").is_file() {
            return Err(TestbotError::NoYarp(dir.to_owned()));
        }
        let port = free_port()?;
        let conf = work.join("yarp-conf");
        let logs = work.join("yarp-logs");
        for d in [&conf, &logs] {
            std::fs::create_dir_all(d).map_err(|e| TestbotError::Start {
                what: d.display().to_string(),
                why: e.to_string(),
            })?;
        }
        let mut bot = Self {
            dir: dir.to_owned(),
            conf,
            logs,
            port,
            prefix: prefix.to_owned(),
            server: None,
            arm: None,
            torso: None,
        };
        bot.write_conf()?;
        bot.start_part(Part::NameServer)?;
        bot.start_part(Part::RightArm)?;
        bot.start_part(Part::Torso)?;
        Ok(bot)
    }

    fn write_conf(&self) -> Result<(), TestbotError> {
        std::fs::write(
            self.conf.join("yarp.conf"),
            format!("127.0.0.1 {} yarp\n", self.port),
        )
        .map_err(|e| TestbotError::Start {
            what: "yarp.conf".into(),
            why: e.to_string(),
        })
    }

    /// The name server's address.
    pub fn name_server_addr(&self) -> SocketAddr {
        SocketAddr::from(([127, 0, 0, 1], self.port))
    }

    /// A client of its name server.
    pub fn name_server(&self) -> NameServer {
        NameServer::new(self.name_server_addr())
    }

    /// The private `YARP_CONFIG_HOME` (for YARP tools run beside the robot).
    pub fn config_home(&self) -> &Path {
        &self.conf
    }

    /// The YARP build's directory.
    pub fn yarp_dir(&self) -> &Path {
        &self.dir
    }

    /// A command for one of the YARP build's programs, with the robot's environment.
    pub fn command(&self, program: &str) -> Command {
        let mut c = Command::new(self.dir.join("bin").join(program));
        c.env("LD_LIBRARY_PATH", self.dir.join("lib"))
            .env("YARP_DATA_DIRS", self.dir.join("share/yarp"))
            .env("YARP_CONFIG_HOME", &self.conf)
            .env("YARP_IP", "127.0.0.1")
            .env("YARP_COLORED_OUTPUT", "0")
            .stdin(Stdio::null());
        c
    }

    fn log(&self, name: &str) -> Result<Stdio, TestbotError> {
        let f = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(self.logs.join(format!("{name}.log")))
            .map_err(|e| TestbotError::Start {
                what: name.into(),
                why: e.to_string(),
            })?;
        Ok(Stdio::from(f))
    }

    fn spawn(&self, name: &str, program: &str, args: &[&str]) -> Result<Child, TestbotError> {
        let mut c = self.command(program);
        c.args(args).stdout(self.log(name)?).stderr(self.log(name)?);
        c.spawn().map_err(|e| TestbotError::Start {
            what: name.into(),
            why: e.to_string(),
        })
    }

    /// Starts (again) one of its processes and waits until it is registered.
    pub fn start_part(&mut self, part: Part) -> Result<(), TestbotError> {
        let port = self.port.to_string();
        let (name, registered) = match part {
            Part::NameServer => {
                self.write_conf()?;
                let child = self.spawn(
                    "yarpserver",
                    "yarpserver",
                    &["--read", "--ip", "127.0.0.1", "--socket", &port],
                )?;
                self.server = Some(child);
                ("yarpserver", "/root".to_owned())
            }
            Part::RightArm | Part::Torso => {
                let (board, joints) = if part == Part::RightArm {
                    ("right_arm", "16")
                } else {
                    ("torso", "3")
                };
                let name = format!("{}/{board}", self.prefix);
                let child = self.spawn(
                    board,
                    "yarpdev",
                    &[
                        "--device",
                        "controlBoard_nws_yarp",
                        "--subdevice",
                        "fakeMotionControl",
                        "--name",
                        &name,
                        "--GENERAL::Joints",
                        joints,
                        "--period",
                        "0.01",
                    ],
                )?;
                if part == Part::RightArm {
                    self.arm = Some(child);
                } else {
                    self.torso = Some(child);
                }
                (board, format!("{name}/rpc:i"))
            }
        };
        let ns = self.name_server();
        let deadline = Instant::now() + Duration::from_secs(30);
        while Instant::now() < deadline {
            if matches!(ns.query(&registered), Ok(Some(_))) {
                return Ok(());
            }
            if let Some(c) = self.child(part).as_mut()
                && let Ok(Some(status)) = c.try_wait()
            {
                return Err(TestbotError::Start {
                    what: name.into(),
                    why: format!(
                        "exited ({status}); see {}",
                        self.logs.join(format!("{name}.log")).display()
                    ),
                });
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        Err(TestbotError::Start {
            what: name.into(),
            why: format!("{registered} not registered after 30 s"),
        })
    }

    fn child(&mut self, part: Part) -> &mut Option<Child> {
        match part {
            Part::NameServer => &mut self.server,
            Part::RightArm => &mut self.arm,
            Part::Torso => &mut self.torso,
        }
    }

    /// Kills one of its processes (SIGKILL, as a crash) and waits for it.
    pub fn kill(&mut self, part: Part) {
        if let Some(mut c) = self.child(part).take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }

    /// The log directory.
    pub fn logs(&self) -> &Path {
        &self.logs
    }
}

impl Drop for TestRobot {
    fn drop(&mut self) {
        self.kill(Part::Torso);
        self.kill(Part::RightArm);
        self.kill(Part::NameServer);
    }
}

//! Probes a control board: `cargo run -p catchds-yarp --example probe -- 127.0.0.1:10000 /icub/right_arm`.
use catchds_yarp::board::Board;
use catchds_yarp::name::NameServer;
use catchds_yarp::port::InputPort;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let ns = NameServer::locate(args.get(1).map(String::as_str))?;
    let base = args.get(2).map_or("/icub/right_arm", String::as_str);
    let mut b = Board::connect(&ns, base, "/probe")?;
    println!("axes {}", b.axes());
    println!("llim 0: {:?}", b.limits(0));
    println!(
        "modes: {:?}",
        b.control_modes().map(|m| m
            .iter()
            .map(|&v| catchds_yarp::bottle::vocab_text(v))
            .collect::<Vec<_>>())
    );
    println!("encs: {:?}", b.encoders());
    for j in 0..7 {
        b.set_control_mode(j, catchds_yarp::board::MODE_POSITION_DIRECT)?;
    }
    b.stream_position_direct(
        &[0, 1, 2, 3, 4, 5, 6],
        &[10.0, 11.0, 12.0, 13.0, 14.0, 15.0, 16.0],
    )?;
    std::thread::sleep(std::time::Duration::from_millis(50));
    println!("encs after dpog: {:?}", b.encoders());
    b.position_move(&[7, 8], &[20.0, 21.0])?;
    std::thread::sleep(std::time::Duration::from_millis(50));
    println!("encs after posg: {:?}", b.encoders());
    let port = InputPort::open(&ns, "/probe/state:i", |m| {
        println!(
            "from {} env {:?} {:?}",
            m.from,
            m.envelope,
            catchds_yarp::board::decode_vector(&m.payload).map(|v| v.len())
        );
    })?;
    port.subscribe(&format!("{base}/state:o"))?;
    std::thread::sleep(std::time::Duration::from_millis(100));
    Ok(())
}

//! Property tests: random telegrams (random scans with random channel counts and values, every
//! start-up command, unknown commands) → emit → parse → equal, in both dialects, framed and cut
//! into random chunks; and parse/deframe never panic on arbitrary or mutated bytes.

use agv_cola::{
    AccessRequest, Channel, ChannelName, CommandType, DEFAULT_MAX_TELEGRAM, Deframer, DeviceState,
    DeviceStatus, Dialect, Encoder, Event, Ident, OutputRange, Position, RawTelegram, ScanConfig,
    ScanConfigStatus, ScanData, ScanDataConfig, ScanTime, SopasError, StatusDetails, Telegram,
};
use proptest::prelude::*;
use proptest::strategy::Union;

fn float() -> impl Strategy<Value = f32> {
    // Any bit pattern except NaN (NaN != NaN would fail the equality, not the codec).
    any::<u32>().prop_map(|b| {
        let f = f32::from_bits(b);
        if f.is_nan() { 0.0 } else { f }
    })
}

fn ident<const N: usize>() -> impl Strategy<Value = Ident<N>> {
    proptest::array::uniform::<_, N>(0x21u8..=0x7E).prop_map(|b| Ident::new(b).unwrap())
}

fn channel_name() -> impl Strategy<Value = ChannelName> {
    prop_oneof![
        Just(ChannelName::DIST1),
        Just(ChannelName::DIST2),
        Just(ChannelName::RSSI1),
        Just(ChannelName::RSSI2),
        ident::<5>(),
    ]
}

/// Text for a dialect: CoLa-A cannot carry STX/ETX, CoLa-B carries anything.
fn text(dialect: Dialect, max: usize) -> impl Strategy<Value = Vec<u8>> {
    proptest::collection::vec(any::<u8>(), 0..max).prop_map(move |mut v| {
        if dialect == Dialect::ColaA {
            for b in &mut v {
                if *b == 0x02 || *b == 0x03 {
                    *b = b'x';
                }
            }
        }
        v
    })
}

fn channel<T: std::fmt::Debug + Clone + Arbitrary + 'static>(
    max_values: usize,
) -> impl Strategy<Value = Channel<T>> {
    (
        channel_name(),
        float(),
        float(),
        any::<i32>(),
        any::<u16>(),
        proptest::collection::vec(any::<T>(), 0..max_values),
    )
        .prop_map(|(name, scale, offset, start_angle, step, values)| Channel {
            name,
            scale,
            offset,
            start_angle,
            step,
            values,
        })
}

fn position() -> impl Strategy<Value = Position> {
    (proptest::array::uniform6(float()), any::<u8>(), any::<u8>()).prop_map(
        |(f, rotation_type, name_flag)| Position {
            x: f[0],
            y: f[1],
            z: f[2],
            x_rotation: f[3],
            y_rotation: f[4],
            z_rotation: f[5],
            rotation_type,
            name_flag,
        },
    )
}

fn scan_time() -> impl Strategy<Value = ScanTime> {
    (
        any::<u16>(),
        proptest::array::uniform5(any::<u8>()),
        any::<u32>(),
    )
        .prop_map(|(year, b, microsecond)| ScanTime {
            year,
            month: b[0],
            day: b[1],
            hour: b[2],
            minute: b[3],
            second: b[4],
            microsecond,
        })
}

fn event() -> impl Strategy<Value = Event> {
    (ident::<4>(), any::<u32>(), any::<u32>(), any::<i32>()).prop_map(
        |(kind, encoder_position, time_us, angle)| Event {
            kind,
            encoder_position,
            time_us,
            angle,
        },
    )
}

fn scan_data(dialect: Dialect) -> impl Strategy<Value = ScanData> {
    let header = (
        any::<u16>(),
        any::<u16>(),
        any::<u32>(),
        any::<[u8; 2]>(),
        any::<u16>(),
        any::<u16>(),
        any::<u32>(),
        any::<u32>(),
        any::<[u8; 2]>(),
        any::<[u8; 2]>(),
        any::<u16>(),
        (any::<u32>(), any::<u32>()),
    );
    let body = (
        proptest::collection::vec(
            (any::<u32>(), any::<u16>()).prop_map(|(position, speed)| Encoder { position, speed }),
            0..3,
        ),
        proptest::collection::vec(channel::<u16>(60), 0..5),
        proptest::collection::vec(channel::<u8>(60), 0..4),
        proptest::option::of(position()),
        proptest::option::of(text(dialect, 24)),
        proptest::option::of(text(dialect, 24)),
        proptest::option::of(scan_time()),
        proptest::option::of(event()),
    );
    (header, body).prop_map(
        |(
            (v, dn, sn, st, tc, sc, t0, t1, inp, out, res, (sf, mf)),
            (encoders, channels16, channels8, position, device_name, comment, time, event),
        )| ScanData {
            version: v,
            device_number: dn,
            serial_number: sn,
            device_status: st,
            telegram_counter: tc,
            scan_counter: sc,
            time_since_startup_us: t0,
            time_of_transmission_us: t1,
            inputs: inp,
            outputs: out,
            reserved: res,
            scan_frequency: sf,
            measurement_frequency: mf,
            encoders,
            channels16,
            channels8,
            position,
            device_name,
            comment,
            time,
            event,
        },
    )
}

fn scan_config() -> impl Strategy<Value = ScanConfig> {
    (
        any::<u32>(),
        any::<u16>(),
        any::<u32>(),
        any::<i32>(),
        any::<i32>(),
    )
        .prop_map(
            |(frequency, sectors, resolution, start_angle, stop_angle)| ScanConfig {
                frequency,
                sectors,
                resolution,
                start_angle,
                stop_angle,
            },
        )
}

fn scan_data_config() -> impl Strategy<Value = ScanDataConfig> {
    (
        any::<u16>(),
        any::<[bool; 2]>(),
        any::<u8>(),
        any::<u16>(),
        any::<[bool; 4]>(),
        any::<u16>(),
    )
        .prop_map(
            |(output_channel, r, remission_unit, encoder, f, output_interval)| ScanDataConfig {
                output_channel,
                remission: r[0],
                remission_16bit: r[1],
                remission_unit,
                encoder,
                position: f[0],
                device_name: f[1],
                comment: f[2],
                time: f[3],
                output_interval,
            },
        )
}

fn raw_telegram(dialect: Dialect) -> impl Strategy<Value = Telegram> {
    let kinds: Vec<CommandType> = CommandType::ALL
        .into_iter()
        .filter(|k| *k != CommandType::Sfa)
        .collect();
    (
        proptest::sample::select(kinds),
        proptest::collection::vec(0x21u8..=0x7E, 0..12),
        text(dialect, 40),
    )
        .prop_map(|(kind, name, params)| {
            // No modelled command name starts with 'X'.
            let mut n = b"X".to_vec();
            n.extend(name);
            Telegram::Other(RawTelegram {
                kind,
                name: String::from_utf8(n).unwrap(),
                params,
            })
        })
}

fn telegram(dialect: Dialect) -> impl Strategy<Value = Telegram> {
    let simple = prop_oneof![
        Just(Telegram::ReadScanConfig),
        Just(Telegram::ReadOutputRange),
        Just(Telegram::SetScanDataConfigReply),
        Just(Telegram::StartMeasurement),
        Just(Telegram::StopMeasurement),
        Just(Telegram::ReadStatus),
        Just(Telegram::Run),
        Just(Telegram::PollScanData),
        Just(Telegram::SetColaDialectReply),
        Just(Telegram::SaveParameters),
    ];
    let flags = prop_oneof![
        any::<bool>().prop_map(|success| Telegram::SetAccessModeReply { success }),
        any::<bool>().prop_map(|success| Telegram::RunReply { success }),
        any::<bool>().prop_map(|success| Telegram::SaveParametersReply { success }),
        any::<bool>().prop_map(|enable| Telegram::SubscribeScanData { enable }),
        any::<bool>().prop_map(|enabled| Telegram::SubscribeScanDataReply { enabled }),
        any::<u8>().prop_map(|error| Telegram::StartMeasurementReply { error }),
        any::<u8>().prop_map(|error| Telegram::StopMeasurementReply { error }),
        any::<u16>().prop_map(|c| Telegram::Error(SopasError(c))),
        prop_oneof![Just(Dialect::ColaA), Just(Dialect::ColaB)].prop_map(Telegram::SetColaDialect),
    ];
    let params = prop_oneof![
        (any::<u8>(), any::<u32>()).prop_map(|(level, password_hash)| {
            Telegram::SetAccessMode(AccessRequest {
                level,
                password_hash,
            })
        }),
        scan_config().prop_map(Telegram::ScanConfig),
        scan_config().prop_map(Telegram::SetScanConfig),
        (any::<u8>(), scan_config()).prop_map(|(s, config)| Telegram::SetScanConfigReply {
            status: ScanConfigStatus(s),
            config,
        }),
        (any::<u16>(), any::<u32>(), any::<i32>(), any::<i32>()).prop_map(
            |(sectors, resolution, start_angle, stop_angle)| Telegram::OutputRange(OutputRange {
                sectors,
                resolution,
                start_angle,
                stop_angle,
            })
        ),
        scan_data_config().prop_map(Telegram::SetScanDataConfig),
        (
            any::<u16>(),
            any::<bool>(),
            text(dialect, 12),
            text(dialect, 12),
            any::<[u32; 3]>()
        )
            .prop_map(|(state, temperature_flag, time, date, leds)| {
                Telegram::Status(DeviceStatus {
                    state: DeviceState(state),
                    details: StatusDetails::Decoded {
                        temperature_flag,
                        time,
                        date,
                        leds,
                    },
                })
            }),
    ];
    Union::new(vec![
        simple.boxed(),
        flags.boxed(),
        params.boxed(),
        scan_data(dialect)
            .prop_map(|s| Telegram::ScanDataEvent(Box::new(s)))
            .boxed(),
        scan_data(dialect)
            .prop_map(|s| Telegram::ScanDataReply(Box::new(s)))
            .boxed(),
        raw_telegram(dialect).boxed(),
    ])
}

fn dialect() -> impl Strategy<Value = Dialect> {
    prop_oneof![Just(Dialect::ColaA), Just(Dialect::ColaB)]
}

fn dialect_and_telegrams(max: usize) -> impl Strategy<Value = (Dialect, Vec<Telegram>)> {
    dialect().prop_flat_map(move |d| (Just(d), proptest::collection::vec(telegram(d), 1..max)))
}

/// Cuts `bytes` at the given (sorted, deduplicated) points.
fn chunks<'a>(bytes: &'a [u8], cuts: &[usize]) -> Vec<&'a [u8]> {
    let mut points: Vec<usize> = cuts.iter().map(|c| c % (bytes.len() + 1)).collect();
    points.sort_unstable();
    points.dedup();
    let mut out = Vec::new();
    let mut last = 0;
    for p in points {
        out.push(&bytes[last..p]);
        last = p;
    }
    out.push(&bytes[last..]);
    out
}

/// 512 cases by default; `PROPTEST_CASES=N` for a longer run.
fn cases() -> u32 {
    std::env::var("PROPTEST_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(512)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: cases(), ..ProptestConfig::default() })]

    #[test]
    fn emit_then_parse_is_identity((d, ts) in dialect_and_telegrams(2)) {
        let t = &ts[0];
        let mut payload = Vec::new();
        t.emit(d, &mut payload).unwrap();
        let back = Telegram::parse(d, &payload);
        prop_assert_eq!(back.as_ref(), Ok(t), "payload {}", payload.escape_ascii());
    }

    #[test]
    fn framed_stream_in_random_chunks_round_trips(
        (d, ts) in dialect_and_telegrams(6),
        cuts in proptest::collection::vec(any::<usize>(), 0..20),
        garbage in proptest::collection::vec(any::<u8>(), 0..16),
    ) {
        // Garbage without STX between the telegrams: everything is still delivered, in order,
        // and every garbage byte is counted.
        let garbage: Vec<u8> = garbage.into_iter().filter(|&b| b != 0x02).collect();
        let mut stream = Vec::new();
        for t in &ts {
            stream.extend_from_slice(&garbage);
            t.emit_frame(d, &mut stream).unwrap();
        }
        let mut deframer = Deframer::new(d, DEFAULT_MAX_TELEGRAM);
        let mut got = Vec::new();
        for chunk in chunks(&stream, &cuts) {
            deframer.push(chunk);
            while let Some(p) = deframer.next_telegram() {
                got.push(Telegram::parse(d, p.unwrap()).unwrap());
            }
        }
        prop_assert_eq!(&got, &ts);
        prop_assert_eq!(deframer.stats().bytes_skipped, (garbage.len() * ts.len()) as u64);
        prop_assert_eq!(deframer.stats().telegrams, ts.len() as u64);
        prop_assert_eq!(deframer.buffered(), 0);
    }

    #[test]
    fn scan_data_is_dialect_neutral(s in scan_data(Dialect::ColaA)) {
        // A scan emitted in CoLa-A, parsed, re-emitted in CoLa-B and parsed is unchanged.
        let t = Telegram::ScanDataEvent(Box::new(s));
        let mut a = Vec::new();
        t.emit(Dialect::ColaA, &mut a).unwrap();
        let via_a = Telegram::parse(Dialect::ColaA, &a).unwrap();
        let mut b = Vec::new();
        via_a.emit(Dialect::ColaB, &mut b).unwrap();
        prop_assert_eq!(Telegram::parse(Dialect::ColaB, &b).unwrap(), t);
    }

    #[test]
    fn arbitrary_bytes_never_panic(d in dialect(), bytes in proptest::collection::vec(any::<u8>(), 0..300)) {
        let _ = Telegram::parse(d, &bytes);
        let mut deframer = Deframer::new(d, 64);
        deframer.push(&bytes);
        while let Some(r) = deframer.next_telegram() {
            if let Ok(p) = r {
                let _ = Telegram::parse(d, p);
            }
        }
    }

    #[test]
    fn mutated_telegrams_never_panic(
        (d, ts) in dialect_and_telegrams(2),
        flips in proptest::collection::vec((any::<usize>(), any::<u8>()), 1..6),
        cut in any::<usize>(),
    ) {
        let mut payload = Vec::new();
        ts[0].emit(d, &mut payload).unwrap();
        for (at, v) in flips {
            let n = payload.len();
            payload[at % n] = v;
        }
        let cut = cut % (payload.len() + 1);
        let _ = Telegram::parse(d, &payload);
        let _ = Telegram::parse(d, &payload[..cut]);
    }
}

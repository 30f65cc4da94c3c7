//! `railsteer monitor`: a terminal view of a running launch (ratatui), fed
//! by the launcher's live status (see `railsteer::live`): the mode and the
//! latched fault, per wheelset the offset against its reference and the
//! force, each node's missed deadlines and lost samples, and the end-to-end
//! latency. It reads the run folder's `live.sock` and nothing else, so it
//! cannot disturb the run. `q` (or Esc, or Ctrl-C) quits.

use anyhow::{bail, Context};
use railsteer::live::{LiveStatus, SOCKET};
use ratatui::crossterm::event::{self, Event, KeyCode, KeyEventKind, KeyModifiers};
use ratatui::layout::{Constraint, Layout};
use ratatui::style::{Color, Modifier, Style};
use ratatui::text::Line;
use ratatui::widgets::{Block, Paragraph, Row, Table};
use ratatui::Frame;
use std::io::BufRead as _;
use std::path::{Path, PathBuf};
use std::sync::mpsc;
use std::time::Duration;

/// Options of `railsteer monitor`.
#[derive(clap::Args)]
pub struct Args {
    /// The run folder of the running launch [default: the newest one under
    /// `runs/` that is running].
    #[arg(long)]
    run: Option<PathBuf>,
}

/// What the reader thread hands the screen.
enum Update {
    Status(Box<LiveStatus>),
    /// The launcher closed the socket (the run is over).
    Closed,
}

/// The newest launch folder under `runs/` whose launcher serves a status.
fn newest_running(runs: &Path) -> anyhow::Result<PathBuf> {
    let mut found: Vec<(std::time::SystemTime, PathBuf)> = std::fs::read_dir(runs)
        .with_context(|| {
            format!(
                "reading {} (give the run folder with --run)",
                runs.display()
            )
        })?
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.join(SOCKET).exists())
        .filter_map(|p| Some((std::fs::metadata(p.join(SOCKET)).ok()?.modified().ok()?, p)))
        .collect();
    found.sort();
    match found.pop() {
        Some((_, p)) => Ok(p),
        None => bail!(
            "no running launch under {} (none has a {SOCKET}); give its run folder with --run",
            runs.display()
        ),
    }
}

/// Runs `railsteer monitor`.
pub fn run(args: Args) -> anyhow::Result<u8> {
    let dir = match args.run {
        Some(d) => d,
        None => newest_running(Path::new("runs"))?,
    };
    let sock = dir.join(SOCKET);
    if !dir.is_dir() {
        bail!("{} is not a run folder", dir.display());
    }
    let stream = std::os::unix::net::UnixStream::connect(&sock).with_context(|| {
        format!(
            "connecting to {} (is the launch in {} running?)",
            sock.display(),
            dir.display()
        )
    })?;
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        for line in std::io::BufReader::new(stream).lines() {
            let Ok(line) = line else { break };
            match serde_json::from_str::<LiveStatus>(&line) {
                Ok(s) => {
                    if tx.send(Update::Status(Box::new(s))).is_err() {
                        return;
                    }
                }
                Err(e) => tracing::warn!("a status line that does not parse: {e}"),
            }
        }
        let _ = tx.send(Update::Closed);
    });
    let mut terminal = ratatui::init();
    let result = (|| -> anyhow::Result<()> {
        let (mut last, mut closed) = (None::<Box<LiveStatus>>, false);
        loop {
            while let Ok(u) = rx.try_recv() {
                match u {
                    Update::Status(s) => last = Some(s),
                    Update::Closed => closed = true,
                }
            }
            terminal.draw(|f| draw(f, &dir, last.as_deref(), closed))?;
            if event::poll(Duration::from_millis(100))? {
                if let Event::Key(k) = event::read()? {
                    let ctrl_c =
                        k.code == KeyCode::Char('c') && k.modifiers.contains(KeyModifiers::CONTROL);
                    if k.kind == KeyEventKind::Press
                        && (matches!(k.code, KeyCode::Char('q') | KeyCode::Esc) || ctrl_c)
                    {
                        return Ok(());
                    }
                }
            }
        }
    })();
    ratatui::restore();
    result?;
    Ok(0)
}

fn draw(f: &mut Frame, dir: &Path, s: Option<&LiveStatus>, closed: bool) {
    let [head, wheels, nodes, foot] = Layout::vertical([
        Constraint::Length(5),
        Constraint::Length(7),
        Constraint::Length(8),
        Constraint::Min(1),
    ])
    .areas(f.area());
    let Some(s) = s else {
        f.render_widget(
            Paragraph::new(format!("waiting for the launch in {} ...", dir.display()))
                .block(Block::bordered().title(" railsteer monitor ")),
            head,
        );
        return;
    };
    let mode_style = match s.mode.as_str() {
        "active" => Style::default().fg(Color::Green),
        "latched" => Style::default().fg(Color::Red).add_modifier(Modifier::BOLD),
        _ => Style::default().fg(Color::Yellow),
    };
    let place = match (s.plant_time_s, s.position_m) {
        (Some(t), Some(x)) => format!("plant {t:7.2} s   x {x:7.1} m"),
        _ => "behind the I/O link".to_string(),
    };
    let state = match (&s.ended, closed) {
        (Some(why), _) => format!("run ended: {why}"),
        (None, true) => "the launcher went away".to_string(),
        (None, false) => "running".to_string(),
    };
    let head_text = vec![
        Line::from(format!("run {}   {state}", s.run)),
        Line::from(format!("t {:7.1} s   {place}", s.elapsed_s)),
        Line::styled(
            format!(
                "mode {}   fault {}",
                s.mode,
                s.fault.as_deref().unwrap_or("none")
            ),
            mode_style,
        ),
    ];
    f.render_widget(
        Paragraph::new(head_text).block(Block::bordered().title(" railsteer monitor ")),
        head,
    );
    let rows = s.wheelsets.iter().enumerate().map(|(w, x)| {
        Row::new(vec![
            format!("ws{}", w + 1),
            format!("{:+8.3}", x.offset_mm),
            format!("{:+8.3}", x.reference_mm),
            format!("{:+8.3}", x.offset_mm - x.reference_mm),
            format!("{:+8.2}", x.force_kn),
        ])
    });
    f.render_widget(
        table(
            rows,
            &[
                ("", 6),
                ("offset mm", 12),
                ("reference mm", 14),
                ("error mm", 12),
                ("force kN", 12),
            ],
            " wheelsets ",
        ),
        wheels,
    );
    let rows = s.nodes.iter().map(|n| {
        Row::new(vec![
            n.node.clone(),
            n.steps.to_string(),
            n.deadline_misses.to_string(),
            n.lost_samples.to_string(),
        ])
    });
    f.render_widget(
        table(
            rows,
            &[
                ("node", 12),
                ("steps", 10),
                ("missed", 14),
                ("lost samples", 14),
            ],
            " nodes ",
        ),
        nodes,
    );
    let latency = match &s.end_to_end {
        Some(l) => format!(
            "end to end (last second, sampled every 5 ms): p50 {:.0} µs   p99 {:.0} µs   max {:.0} µs   ({} values)",
            l.p50_us, l.p99_us, l.max_us, l.count
        ),
        None => "end to end: no actuator state in the last second".to_string(),
    };
    f.render_widget(
        Paragraph::new(vec![
            Line::from(latency),
            Line::from(format!(
                "clients dropped for not reading: {}",
                s.clients_dropped
            )),
            Line::from("q quits"),
        ])
        .block(Block::bordered()),
        foot,
    );
}

/// A bordered table titled `title` with `columns` (header, width).
fn table<'a>(
    rows: impl IntoIterator<Item = Row<'a>>,
    columns: &[(&'a str, u16)],
    title: &'a str,
) -> Table<'a> {
    Table::new(rows, columns.iter().map(|c| Constraint::Length(c.1)))
        .header(
            Row::new(columns.iter().map(|c| c.0))
                .style(Style::default().add_modifier(Modifier::BOLD)),
        )
        .block(Block::bordered().title(title))
}

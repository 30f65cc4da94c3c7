//! The monitor's screen (ratatui), for `railsteer monitor` on the vehicle
//! PC (fed from the run folder's `live.sock`) and `railsteer monitor
//! --connect` on another computer (fed over Zenoh by `railsteer-remote`):
//! the mode and the latched fault, per wheelset the offset against its
//! reference and the force, each node's missed deadlines and lost samples,
//! and the end-to-end latency. `q` (or Esc, or Ctrl-C) quits.

use crate::live::LiveStatus;
use ratatui::crossterm::event::{self, Event, KeyCode, KeyEventKind, KeyModifiers};
use ratatui::layout::{Constraint, Layout};
use ratatui::style::{Color, Modifier, Style};
use ratatui::text::Line;
use ratatui::widgets::{Block, Paragraph, Row, Table};
use ratatui::Frame;
use rt_core::exec::clock::monotonic_ns;
use std::sync::mpsc::Receiver;
use std::time::Duration;

/// What a feed hands the screen.
pub enum Update {
    /// The newest status.
    Status(Box<LiveStatus>),
    /// The feed ended, and why (the launcher went away, ...).
    Closed(String),
}

/// A status older than this is shown as stale, ns.
const STALE_NS: u64 = 1_000_000_000;

/// Shows the statuses `rx` brings from `source` (a run folder, a Zenoh
/// endpoint) until the user quits.
pub fn show(source: &str, rx: Receiver<Update>) -> anyhow::Result<()> {
    let mut terminal = ratatui::init();
    let result = (|| -> anyhow::Result<()> {
        let (mut last, mut closed, mut at) = (None::<Box<LiveStatus>>, None::<String>, 0);
        loop {
            while let Ok(u) = rx.try_recv() {
                match u {
                    Update::Status(s) => {
                        last = Some(s);
                        at = monotonic_ns();
                    }
                    Update::Closed(why) => closed = Some(why),
                }
            }
            let age_ns = monotonic_ns().saturating_sub(at);
            let feed = Feed {
                source,
                closed: closed.as_deref(),
                stale_s: (last.is_some() && age_ns > STALE_NS).then_some(age_ns as f64 * 1e-9),
            };
            terminal.draw(|f| draw(f, &feed, last.as_deref()))?;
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
    result
}

/// Where the statuses come from, and how fresh they are.
struct Feed<'a> {
    source: &'a str,
    closed: Option<&'a str>,
    /// Seconds since the last status, when that is more than a second.
    stale_s: Option<f64>,
}

fn draw(f: &mut Frame, feed: &Feed, s: Option<&LiveStatus>) {
    let [head, wheels, nodes, foot] = Layout::vertical([
        Constraint::Length(6),
        Constraint::Length(7),
        Constraint::Length(8),
        Constraint::Min(1),
    ])
    .areas(f.area());
    let Some(s) = s else {
        f.render_widget(
            Paragraph::new(match feed.closed {
                Some(why) => format!("{}: {why}", feed.source),
                None => format!("waiting for a status from {} ...", feed.source),
            })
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
    let state = match (&s.ended, feed.closed, feed.stale_s) {
        (Some(why), _, _) => format!("run ended: {why}"),
        (None, Some(why), _) => why.to_string(),
        (None, None, Some(age)) => format!("no status for {age:.1} s"),
        (None, None, None) => "running".to_string(),
    };
    let head_text = vec![
        Line::from(format!("run {}   {state}", s.run)),
        Line::from(format!("from {}", feed.source)),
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

//! `skelfuse import`: recordings in one of the field's formats into a dataset directory
//! (arguments and import in `skelfuse_data::import::cli`, shared with the Python package).

use anyhow::Result;
use skelfuse_data::import::cli::ImportArgs;
use skelfuse_data::summary::summarize;

pub fn run(a: ImportArgs) -> Result<()> {
    let c = a.format.common();
    eprintln!("reading {} as {}", c.input.display(), a.format.name());
    let bar = indicatif::ProgressBar::new_spinner();
    bar.set_style(indicatif::ProgressStyle::with_template("{spinner} {pos} clips written ({per_sec})  {elapsed}").expect("valid template"));
    let tick = bar.clone();
    let progress: Box<dyn FnMut(usize)> = Box::new(move |n| tick.set_position(n as u64));
    let report = skelfuse_data::import::cli::run(&a, Some(progress));
    bar.finish_and_clear();
    let report = report?;
    let imported = &report.imported;
    let s = summarize(&imported.dataset);
    println!("imported {} clips, {} classes, {} persons into {} in {:.1}s", s.clips, s.classes.len(), s.persons.len(), c.out.display(), report.seconds);
    println!("split: {}", imported.split_note);
    if !imported.absent_views.is_empty() {
        let names: Vec<String> = imported.absent_views.iter().map(|k| k.to_string()).collect();
        println!("left out (no present joint in any clip): {}", names.join(", "));
    }
    for (split, persons) in &s.splits {
        println!("  {split:5} {:5} clips  persons {}", s.split_clips[split], persons.join(" "));
    }
    if !imported.skipped.is_empty() {
        println!("skipped {} bad file(s):", imported.skipped.len());
        for sk in &imported.skipped {
            println!("  {}", sk.reason);
        }
    }
    Ok(())
}

S=$SECONDS; nvidia-smi -L > $OUT/flagcheck.txt; python -c "import jax; print(jax.__version__, jax.devices())" >> $OUT/flagcheck.txt 2>&1
for t in walker2d ant; do (timeout $((${DEAD:-545}-(SECONDS-S))) python benchmarks/expert_vs_brax.py --task $t > $OUT/$t.log 2>&1; echo "$t rc=$? at $((SECONDS-S)) s" >> $OUT/flagcheck.txt) & sleep 5; done; wait
cp benchmarks/results/expert_vs_brax_*$(date +%Y-%m-%d)-NVIDIA* $OUT/ 2>/dev/null; ls benchmarks/results | grep $(date +%Y-%m-%d) >> $OUT/flagcheck.txt

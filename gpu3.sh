S=$SECONDS; nvidia-smi -L > $OUT/flagcheck3.txt
for seed in ${SEEDS:-2 3}; do left=$((${DEAD:-300}-(SECONDS-S))); [ $left -gt 120 ] || break; timeout $left python benchmarks/ppo_throughput.py --total-steps 20000000 --raw-steps 100 --seed $seed --variants softplus+tanh+mb-gae+trunc-mask+adam-eps8+lookahead+init1 > $OUT/ppo_seed$seed.log 2>&1; echo "seed $seed rc=$? at $((SECONDS-S)) s" >> $OUT/flagcheck3.txt; done
cp benchmarks/results/ppo_throughput_ant-$(date +%Y-%m-%d)-NVIDIA* $OUT/ 2>/dev/null; ls benchmarks/results | grep $(date +%Y-%m-%d) >> $OUT/flagcheck3.txt
